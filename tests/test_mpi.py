"""2-rank LIGGGHTS (``run --np 2``, ``mpirun -np 2 liggghts``) against serial runs.

What is compared. A serial and a 2-rank run of the same scene from the generated specimen do
not share a consolidated state: consolidation is itself chaotic (summation order differs
with the domain decomposition) and its convergence check is discrete, so on the 150-grain
cell the 2-rank run converged after 27000 steps instead of 19000 (porosity 0.193 vs 0.199)
and its peak q differed by 40 % -- the spread of a different specimen seed (two seeds of the
400-grain cell differ by 8 % in q within 0.5 % axial strain, 30 % at the peak). The physics
of the coupled shear stage is compared instead from one consolidated state: a serial run is
killed after its second checkpoint, and two copies of it are resumed, one serial and one on
2 ranks (a checkpoint written on 1 rank is read on 2). Within WINDOW of axial strain after
the checkpoint the 2-rank curve must match the serial one by the metric of test_checkpoint
(max |dq| / max q and max |d eps_v| / eps_a,end below 1 %); the deviation over the rest of
the curve is printed, not asserted. Measured (LIGGGHTS 3.8.0, Open MPI, 2 cores): calcite
dissolution, 150 grains: 0.000 % over the whole curve. MICP, 150 grains at 100 kPa with
bonds breaking: 0.000 % up to ~1.1 % axial strain, then the curves part at a bond-breakage
/ slip event (14.6 % by 1.5 %, 63 % by 2 % in pointwise q: the same stick-slip drops at
different moments; bonds intact 260 vs 261 at the end), which is why the assertion stops at
WINDOW. On another machine (2026-12-16) the MICP curves were bit-identical for 3300 steps after the
checkpoint, through two bond breaks, and parted at the third (0.41 % axial strain; 280 bonds on
both); so for MICP the test asserts bit-identity up to the first difference, requires that this
stretch covers at least one bond break and 0.2 % of strain, and bounds the bonds broken by the
end (the same stick-slip events, at other moments). Speed on these tiny cells: 2 ranks ~ 1 rank (~10000 steps/s) when both cores are free;
~10x slower when another process shares a core (Open MPI busy-waits; a hand-run deck too).
"""

import shutil
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import HAVE_LIGGGHTS, small_scene_overrides
from test_checkpoint import BASE, SCENES, assert_contiguous, curve_deviation, kill_after_checkpoint

HAVE_MPIRUN = shutil.which("mpirun") is not None

pytestmark = [
    pytest.mark.engine,
    pytest.mark.skipif(not HAVE_LIGGGHTS, reason="LIGGGHTS binary 'liggghts' not on PATH"),
    pytest.mark.skipif(not HAVE_MPIRUN, reason="Open MPI launcher 'mpirun' not on PATH "
                       "(apt-get install openmpi-bin): 2-rank runs cannot be started"),
]

WINDOW = 0.006
LOW_STRESS = ["consolidation.stress=1e5", "shear.confining_stress=1e5", "consolidation.vel_max=0.05",
              "consolidation.rest_ratio=1e-3", "cell.void_ratio=0.3", "cell.seed=2"]
"""100 kPa from a denser generated specimen (e = 0.3): the walls' approach at 0.05 m/s is short, 27,000 steps
of stage 1 instead of 119,000 at the default e = 0.54. Seed 2: bit-identical on 1 and 2 ranks for 0.36 % of
strain after the checkpoint through 5 bond breaks (measured; the default seed 12345 parts at 0.15 %, too soon for the assertion below)."""
MICP = (small_scene_overrides(n=150, strain=0.008) + LOW_STRESS
        + ["shear.chunk_steps=400", "output.checkpoint_every=2", 'chemistry.model="micp"',
           "micp.chemical_duration=0", "micp.settle_steps=500", 'micp.preset="paper"', "micp.tensile_strength=2e5",
           "micp.shear_strength=2e5", "micp.bond_watch=false"])
"""MICP on 1 and 2 ranks with the same chunks: without the bond watch ('auto' runs it on one rank only)."""
CASES = {"calcite": BASE + SCENES["calcite"] + ["shear.axial_strain_end=0.01"], "micp": MICP}
"""The calcite case to 1 % (test_checkpoint's goes to 2 %): the comparison window ends before 1 %."""


def _resume(run_dir, ranks):
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "liggchem", "run", "--quiet", "--resume", str(run_dir),
                           "--np", str(ranks)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return time.monotonic() - t0


@pytest.fixture(scope="module", params=sorted(CASES))
def serial_and_two_ranks(request, tmp_path_factory):
    name = request.param
    base = tmp_path_factory.mktemp(f"mpi-{name}")
    manifest = kill_after_checkpoint(base / "cut", CASES[name], index=2)
    shutil.copytree(base / "cut", base / "np1")
    shutil.copytree(base / "cut", base / "np2")
    wall = {ranks: _resume(base / f"np{ranks}", ranks) for ranks in (1, 2)}
    return name, base, manifest, wall


@pytest.mark.slow
def test_two_ranks_give_the_serial_curve_from_one_checkpoint(serial_and_two_ranks):
    name, base, manifest, wall = serial_and_two_ranks
    one = assert_contiguous(base / "np1", 100)
    two = assert_contiguous(base / "np2", 100)
    log = (base / "np2" / "log.resume-1.liggghts").read_text()
    assert "2 by 1 by 1 MPI processor grid" in log or "1 by 2 by 1 MPI processor grid" in log
    after = one["step"].to_numpy() > manifest["step"]
    window = after & (one["eps_axial"].to_numpy() <= one["eps_axial"][~after].iloc[-1] + WINDOW)
    dq, dv = curve_deviation(one, two, window)
    whole = curve_deviation(one, two, after)
    eps = one["eps_axial"].to_numpy()
    growth = ", ".join(f"{100 * curve_deviation(one, two, after & (eps <= e))[0]:.2f} % to eps_a {e:g}"
                       for e in (0.005, 0.01, 0.015, 0.02) if (after & (eps <= e)).any())
    print(f"\n{name}: serial vs 2 ranks from step {manifest['step']}: max|dq|/max q {100 * dq:.3f} %, "
          f"max|d eps_v|/eps_a {100 * dv:.3f} % within {WINDOW}; whole curve {100 * whole[0]:.3f} % "
          f"({growth}); resume wall 1 rank {wall[1]:.1f} s, 2 ranks {wall[2]:.1f} s")
    if name != "micp":
        assert dq < 0.01 and dv < 0.01
    else:
        with h5py.File(base / "np1" / "results.h5", "r") as f, h5py.File(base / "np2" / "results.h5", "r") as g:
            n1, n2 = f["macro/bonds_intact"][()], g["macro/bonds_intact"][()]
            b1, b2 = f["chemistry/bonds/break_step"][()], g["chemistry/bonds/break_step"][()]
            longest = float(f["chemistry/bonds/r0_m"][()].max())
        assert n1[0] > 0, "the MICP case created no bonds"
        assert n1[-1] < n1[0], "no bond broke: the case does not exercise breakage"
        q1, q2 = one["q_Pa"].to_numpy()[after], two["q_Pa"].to_numpy()[after]
        steps = one["step"].to_numpy()[after]
        differ = q1 != q2
        parted = int(steps[np.argmax(differ)]) if differ.any() else int(steps[-1]) + 1
        same_eps = float(one["eps_axial"][after].to_numpy()[:max(1, np.argmax(differ))][-1]
                         - one["eps_axial"][~after].iloc[-1]) if differ.any() else WINDOW
        broke_before = np.count_nonzero((b1 > manifest["step"]) & (b1 < parted))
        print(f"bonds intact: serial {n1[0]} -> {n1[-1]}, 2 ranks {n2[0]} -> {n2[-1]}; bit-identical up to "
              f"step {parted} ({100 * same_eps:.2f} % strain after the checkpoint, {broke_before} bond(s) broken)")
        assert same_eps >= 0.002 and broke_before >= 1
        assert np.array_equal(np.sort(b1[(b1 >= 0) & (b1 < parted)]), np.sort(b2[(b2 >= 0) & (b2 < parted)]))
        assert abs(int(n1[-1]) - int(n2[-1])) <= max(3, 0.05 * n1[0])
        # the bonded deck (and so the resumed one) sets a ghost cutoff covering the longest bond
        for deck in ("in.setup_bonded", "in.resume"):
            words = next(line for line in (base / "np2" / deck).read_text().splitlines()
                         if line.startswith("communicate")).split()
            assert words[4] == "cutoff" and float(words[5]) >= 1.2 * longest, words
