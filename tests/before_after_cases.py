"""The cells of the before/after test: results that a redesign must not move, on any machine.

A granular packing is chaotic: one ulp in a grain position grows by about ten orders of magnitude
over the ~20,000 steps of a converged stage 1 and a percent of shear, and a stage 1 that ends at a
convergence check can end one check earlier on another machine, so a stored trajectory of the
shipped protocol cannot be compared from machine to machine. These cells are built not to branch
on round-off and to stay short enough that round-off cannot grow:

- stage 1 has a fixed length (``consolidation.check_every = consolidation.max_steps``: one check,
  whatever it finds), from a dense generated specimen (void ratio 0.3) so that contacts, force
  chains and bonds exist after it;
- the shear is short (0.5-1 % of axial strain), and a creep stage has a few chemical steps with
  relaxations of bounded length;
- no chunk length is computed from a measured quantity: adaptive coupling runs with a tolerance so
  small that every chunk is at ``shear.min_chunk_steps``, and MICP's predicted-failure checks and
  its bond watch are off (``micp.check_lookahead = 0``, ``micp.bond_watch = false``: a chunk the watch
  ends is where a bond passes a length), so a last-digit change cannot move a chunk end by a step (the
  planners themselves are tested as functions: tests/test_coupling.py, tests/test_bond_overload.py);
- the specimen is the same bit for bit on every machine (``cell.generator = "rearrange"``).

Every test type and chemistry model shipped is covered. The references in
tests/data/before_after/ are written by tests/data/make_fixtures/make_before_after.py; the test
compares with a tolerance measured against what moves round-off (tests/test_before_after.py).
"""

from __future__ import annotations

from pathlib import Path

FIXED_STAGE1 = ["consolidation.check_every=3000", "consolidation.max_steps=3000"]
"""Stage 1 of 3000 steps whatever its convergence check finds: no branch on round-off."""
CELL_2D = ["cell.n_grains=150", "cell.void_ratio=0.3", "output.sample_every=100", "output.plots=false",
           *FIXED_STAGE1]
CELL_3D = ["cell.n_grains=200", "cell.void_ratio=0.9", "output.sample_every=100", "output.plots=false",
           *FIXED_STAGE1]
SHEAR_2D = ["shear.axial_strain_end=0.01", "shear.chunk_steps=500"]
SHEAR_3D = ["shear.axial_strain_end=0.005", "shear.chunk_steps=400"]
LOW_STRESS = ["consolidation.stress=1e5", "shear.confining_stress=1e5", "consolidation.vel_max=0.05"]
WEAK_BONDS = ["micp.settle_steps=500", "micp.chemical_duration=1e5", "micp.tensile_strength=5e4",
              "micp.shear_strength=5e4", "micp.check_lookahead=0", "micp.bond_watch=false"]
"""Bonds weak enough that some break in the short shear (the release ramp and the servo raise with them)."""
CLAMPED = ['shear.coupling="adaptive"', "shear.adaptive_tolerance=1e-6", "shear.max_chunk_steps=2000"]
"""Adaptive coupling whose every chunk is clamped at shear.min_chunk_steps (its code path, no measured length)."""
CREEP = ["numerics.n_classes=8", "creep.duration=3e6", "creep.check_every=500", "creep.max_relax_steps=2000"]
"""A few chemical steps; relaxations end at rest or after 2000 steps (loading: 10,000), whichever comes first."""

CASES: dict[str, tuple[str, list[str]]] = {
    # the biaxial cell, no chemistry, fixed chunks, a checkpoint on the way
    "mechanical": ("default", [*CELL_2D, *SHEAR_2D, "output.checkpoint_every=3"]),
    # calcite, stress law, per grain, 4 classes, adaptive coupling, staged stiffness changes
    "dissolution": ("dissolution_calcite_stress", [
        *CELL_2D, *SHEAR_2D, "numerics.n_classes=4", "dissolution.chemical_duration=3e6", *CLAMPED,
        "shear.min_chunk_steps=250"]),
    # deformation law, per contact
    "dissolution_contact": ("dissolution_calcite_deformation", [
        *CELL_2D, *SHEAR_2D, "numerics.n_classes=4", 'dissolution.bookkeeping="per_contact"',
        "dissolution.chemical_duration=3e7"]),
    # MICP (paper preset): treatment, bonds growing and breaking, release ramp, fixed chunks
    "micp": ("micp_treated_dense", [*CELL_2D, "cell.n_grains=80", "shear.axial_strain_end=0.007", *LOW_STRESS,
                                    *WEAK_BONDS, 'shear.coupling="fixed"', "shear.chunk_steps=500"]),
    # the 3D triaxial cell: no chemistry (with a checkpoint), dissolution, MICP
    "triaxial3d": ("triaxial_3d", [*CELL_3D, *SHEAR_3D, "output.checkpoint_every=3"]),
    "triaxial3d_dissolution": ("triaxial_3d", [
        *CELL_3D, *SHEAR_3D, 'chemistry.model="dissolution"', 'dissolution.mineral="calcite"', "numerics.n_classes=4",
        "dissolution.chemical_duration=3e6"]),
    "triaxial3d_micp": ("triaxial_3d", [*CELL_3D, *SHEAR_3D, 'chemistry.model="micp"', 'micp.preset="paper"',
                                        *LOW_STRESS, *WEAK_BONDS, *CLAMPED, "shear.min_chunk_steps=200"]),
    # oedometric creep with calcite dissolution, monolayer and cuboid
    "oedometer": ("oedometer", [*CELL_2D, "cell.n_grains=120", *CREEP, "creep.max_chem_steps=10"]),
    "oedometer_3d": ("oedometer", ["cell.test='oedometer_3d'", *CELL_3D, *CREEP, "creep.max_chem_steps=6"]),
}

TABLES = ("macro.csv", "consolidation.csv", "creep.csv")
"""The run's tables a case compares (those it has)."""


def scene(name: str, extra: list[str] | tuple[str, ...] = ()):
    """The validated scene of a case, with ``extra`` overrides after the case's own."""
    import liggchem as lc

    scene_name, overrides = CASES[name]
    return lc.Scene.load(scene_name, set=[*overrides, *extra])


def run_case(name: str, run_dir: Path, extra: list[str] | tuple[str, ...] = ()) -> Path:
    """Run one case into ``run_dir`` through the public API; returns the run directory."""
    import liggchem as lc

    lc.run(scene(name, extra), run_dir)
    return Path(run_dir)
