"""Snapshots of liggchem's own runs that ``liggchem analyze`` reads whole (issue 27 item 3).

``liggchem.liggghts.snapshots.snapshot_commands`` gives the commands; the engine test renders the
3D triaxial cell the normal way, runs its stage 1 by hand with them, and analyses the snapshot
as ``liggchem analyze --run`` does.
"""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import needs_liggghts
from liggchem.liggghts import dumps, snapshots

from test_analysis_tutorials import frames  # noqa: E402


def test_snapshot_columns_per_dimension_and_wall_kind():
    three = snapshots.snapshot_commands(3, "mesh", None)
    assert three.definitions == ("compute lgc_pgl all pair/gran/local pos id force_normal force_tangential delta",
                                 "compute lgc_wgl all wall/gran/local pos id force_normal force_tangential delta")
    atoms, contacts, walls = three.commands
    assert atoms.split()[4:] == ["id", "type", "x", "y", "z", "radius", "vx", "vy", "vz", "fx", "fy", "fz"]
    assert contacts.split()[3] == "dumps/contacts.*.dump" and contacts.split()[-1] == "c_lgc_pgl[16]"
    assert walls.split()[3] == "dumps/walls.*.dump" and walls.split()[-1] == "c_lgc_wgl[16]"
    two = snapshots.snapshot_commands(2, "primitive", "id force history", pattern="out/{kind}.dump")
    assert two.definitions == ()  # the session's compute pgl is dumped; the engine writes nothing for primitives
    assert two.commands[0].split()[4:] == ["id", "type", "x", "y", "z", "radius", "vx", "vy", "fx", "fy"]
    assert two.commands[1].split()[-1] == "c_pgl[9]" and len(two.commands) == 2 and "walls" not in two.files
    for bad in ({"dim": 1}, {"walls": "cylinder"}, {"pattern": "dumps/x.dump"}):
        args = {"dim": 3, "walls": "mesh", "contact_keywords": None, **bad}
        with pytest.raises(ValueError):
            snapshots.snapshot_commands(args.pop("dim"), args.pop("walls"), args.pop("contact_keywords"), **args)


def test_known_computes_name_every_column_the_commands_dump():
    deck = "pair_style gran model hooke/stiffness tangential history\n" + snapshots.KNOWN_COMPUTES
    for line in snapshots.snapshot_commands(3, "mesh", None).commands[1:]:
        cols = line.split()[4:]
        table = pd.DataFrame(np.zeros((1, len(cols))), columns=cols)
        frame = dumps.Frame(0, "local", None, table, "x.dump")
        named = dumps.name_local_columns_from_deck(frame, deck)
        assert {"id1", "id2"} <= set(named.columns) or {"mesh", "tri", "id", "xc"} <= set(named.columns)


def _render(tmp_path, contact_compute):
    import liggchem as lc
    from liggchem.testtypes import deck as build

    scene = lc.Scene.load("triaxial_3d", set={"cell.n_grains": 300})
    build(scene, contact_compute=contact_compute).write(tmp_path)
    (tmp_path / "dumps").mkdir()
    return scene


def _run(tmp_path, lines):
    (tmp_path / "in.stage1").write_text("\n".join(lines) + "\n")
    proc = subprocess.run(["liggghts", "-in", "in.stage1", "-log", "none", "-echo", "none"], cwd=tmp_path,
                          capture_output=True, text=True, errors="replace", timeout=300)
    assert proc.returncode == 0 and "ERROR" not in proc.stdout, proc.stdout[-2000:]
    return proc.stdout


def _analyze(*args):
    return subprocess.run([sys.executable, "-m", "liggchem", "analyze", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_3d_run_at_1MPa_gives_a_plausible_coordination_with_its_wall_contacts(tmp_path):
    """A triaxial_3d run of the pipeline with grain snapshots (output.atoms_every): its deck defines the
    wall-contact compute beside the contact compute, and every snapshot holds all six walls' contacts."""
    import liggchem as lc

    scene = lc.Scene.load("triaxial_3d", set={"cell.n_grains": 300, "output.atoms_every": 1, "output.plots": False,
                                              "shear.axial_strain_end": 0.0005, "shear.chunk_steps": 400,
                                              # stage 1 to a tenfold looser rest: the subject is the analysis
                                              "consolidation.rest_ratio": 1e-3, "consolidation.check_every": 1000})
    run = lc.run(scene, tmp_path / "run")
    assert run.status == "finished" and run.consolidation is not None
    setup = (run.path / "in.setup").read_text()
    assert f"compute         {snapshots.WALL_COMPUTE_ID} all wall/gran/local" in setup
    wall_dumps = sorted((run.path / "dumps").glob("walls.*.dump"), key=lambda f: int(f.name.split(".")[1]))
    wall_dump = wall_dumps[-1]  # the snapshot after the last chunk
    step = max(frames(wall_dump))
    walls = frames(wall_dump)[step]
    contacts = frames(run.path / "dumps" / f"contacts.{step}.dump")[step]
    atoms = (run.path / "dumps" / f"atoms.{step}.dump").read_text()
    assert "vz" in atoms.splitlines()[8] and "fz" in atoms.splitlines()[8]  # the 3D columns
    proc = _analyze("--run", run.path)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr
    s = pd.read_csv(run.path / "analysis" / "summary.csv").iloc[-1]
    assert s["dim"] == 3 and s["n_grains"] == 300 and s["timestep"] == step
    assert 4.0 <= s["Z_m"] <= 6.0 and s["rattler_fraction"] < 0.2, s[["Z", "Z_m", "rattler_fraction"]]
    # wall contacts counted apart: every row of the wall dump, all six meshes; grain pairs from the other dump
    assert s["n_wall_contacts"] == len(walls[1]) > 0 and s["n_contacts"] == len(contacts[1])
    w = pd.read_csv(run.path / "analysis" / "walls.csv")
    assert sorted(w["mesh"].unique()) == [0, 1, 2, 3, 4, 5]
    assert s["Z"] == pytest.approx(2 * len(contacts[1]) / 300, rel=1e-9)  # summary.csv keeps 10 digits
    assert run.analyze().summary.iloc[-1]["Z_m"] == pytest.approx(s["Z_m"], rel=1e-9)  # the API reads the same
    tmp_path = run.path
    # the snapshot of the issue (no wall dump): 100 % rattlers, now with a warning saying why
    for f in wall_dumps:
        f.rename(tmp_path / f"{f.name}.off")
    proc = _analyze("--run", tmp_path, "--overwrite")
    assert proc.returncode == 0, proc.stderr
    assert "warning:" in proc.stderr and "mesh walls (fix walls wall/gran ... mesh) have no wall-contact dump" in proc.stderr
    bare = pd.read_csv(tmp_path / "analysis" / "summary.csv").iloc[-1]
    assert bare["rattler_fraction"] > 0.9 and bare["Z"] == s["Z"]


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_snapshot_without_a_contact_compute_defines_both(tmp_path):
    _render(tmp_path, None)
    snap = snapshots.snapshot_commands(3, "mesh", None)
    _run(tmp_path, ["include in.setup", *snap.definitions, "run 300", *snap.commands])
    proc = _analyze("--run", tmp_path)
    assert proc.returncode == 0, proc.stderr
    s = pd.read_csv(tmp_path / "analysis" / "summary.csv").iloc[0]
    raw = {k: frames(next((tmp_path / "dumps").glob(f"{k}.*.dump")))[300] for k in ("contacts", "walls")}
    assert s["n_contacts"] == len(raw["contacts"][1]) and s["n_wall_contacts"] == len(raw["walls"][1])
