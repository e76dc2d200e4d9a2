"""Engine tests: real LIGGGHTS runs on small cells that assert physics and failure handling."""

import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
import pytest

from conftest import needs_liggghts, small_scene_overrides
from liggchem import macro
from liggchem.testtypes import biaxial
from liggchem import driver
from liggchem.testtypes import deck as build
from liggchem.pipeline.progress import Progress
from liggchem.errors import EngineError, EngineNotFound
from liggchem.rundir import macro_table
from liggchem.scene import load

pytestmark = [pytest.mark.engine, needs_liggghts]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    scene = load(None, small_scene_overrides(n=150, strain=0.012))
    out = tmp_path_factory.mktemp("small") / "run"
    summary = driver.run(scene, out, progress=Progress(None))
    return scene, summary, out


@pytest.mark.slow
def test_servo_reaches_sigma0_and_rest(small_run):
    scene, summary, out = small_run
    assert summary.consolidated
    stage1 = pd.read_csv(out / "consolidation.csv")
    last = stage1.iloc[-1]
    for wall in ("left", "right", "bottom", "top"):
        assert abs(last[f"sigma_{wall}_Pa"] / scene.consolidation.stress - 1) < scene.consolidation.tolerance
    # consolidation densifies the generated specimen (porosity 0.35) substantially
    assert last["porosity"] < summary.porosity_generated - 0.1


def test_sigma3_held_and_q_rises_during_short_shear(small_run):
    scene, summary, out = small_run
    table = macro.read_macro_csv(out / "macro.csv")
    assert list(table.columns) == list(biaxial.TEST.cell.layout.macro_columns)  # no model: no model columns
    assert len(table) >= 5
    dev = table["sigma3_Pa"] / scene.shear.confining_stress - 1
    # a 150-grain cell has ~20 grains per lateral wall: instantaneous samples fluctuate
    assert abs(dev.mean()) < 0.01
    assert dev.abs().max() < 0.05
    assert table["q_Pa"].iloc[:3].is_monotonic_increasing
    assert table["q_Pa"].max() > 0.3 * scene.shear.confining_stress
    assert table["eps_axial"].iloc[-1] == pytest.approx(scene.shear.axial_strain_end, rel=0.05)
    assert (table["time_chem_s"] == 0).all()


def test_results_h5_layout_and_metadata(small_run):
    scene, summary, out = small_run
    with h5py.File(out / "results.h5", "r") as f:
        assert f.attrs["status"] == "finished"
        assert "LIGGGHTS-PUBLIC" in f.attrs["liggghts_version"]
        assert f.attrs["thickness_m"] == pytest.approx(scene.cell.thickness)
        assert f.attrs["timestep_s"] > 0 and f.attrs["wall_clock_s"] > 0
        assert f.attrs["seed"] == scene.cell.seed
        csv = macro.read_macro_csv(out / "macro.csv")
        assert np.allclose(f["macro/q_Pa"][()], csv["q_Pa"], rtol=1e-9)
        assert f["chunks/index"].shape[0] == f.attrs["shear_chunks"]
        assert f["consolidation"].attrs["converged"] == 1
    for name in ("log.liggghts", "scene.toml", "in.liggchem", "specimen.data", "consolidation.csv"):
        assert (out / name).exists()


@pytest.mark.slow
def test_hand_run_of_rendered_deck_reproduces_codriven_curve(small_run, tmp_path):
    scene, summary, out = small_run
    build(scene).write(tmp_path)
    proc = subprocess.run(["liggghts", "-in", "in.liggchem", "-log", "none"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:]
    hand = macro_table(tmp_path)
    co = macro.read_macro_csv(out / "macro.csv")
    assert list(hand["step"]) == list(co["step"])
    scale = co["q_Pa"].abs().max()
    assert np.max(np.abs(hand["q_Pa"] - co["q_Pa"])) <= 0.01 * scale
    assert np.allclose(hand["eps_vol"], co["eps_vol"], atol=1e-4)


def fail_in_chunk(n):
    """An engine hook: the n-th shear chunk's run is preceded by a command the engine refuses (an
    engine failure that is nobody's intent: a model's bad intent is refused before the engine, see
    tests/test_reliability_plugins.py)."""
    def hook(engine):
        real = engine.run

        def run(steps, setup=True, chunk=None, before=()):
            if chunk and chunk.startswith(f"shear chunk {n}/"):
                before = [*before, "fix lc_bad all no_such_fix_style"]
            return real(steps, setup=setup, chunk=chunk, before=before)

        engine.run = run
    return hook


@pytest.mark.slow
def test_engine_failure_mid_shear_is_typed_and_keeps_finished_chunks(tmp_path):
    scene = load(None, small_scene_overrides(n=80, strain=0.01))
    out = tmp_path / "run"
    with pytest.raises(EngineError) as info:
        driver.run(scene, out, progress=Progress(None), engine_hook=fail_in_chunk(3))
    err = info.value
    assert err.chunk.startswith("shear chunk 3/")
    assert any("ERROR" in line for line in err.last_lines)
    assert str(out) in str(err)
    table = macro.read_macro_csv(out / "macro.csv")
    with h5py.File(out / "results.h5", "r") as f:
        assert f.attrs["status"].startswith("failed in shear chunk 3/")
        assert f["chunks/index"].shape[0] == 2
        assert f["macro/step"].shape[0] == len(table) > 0
    assert table["step"].max() <= table["step"].min() + 2 * scene.shear.chunk_steps
    assert "reason:" in (out / "engine_error.txt").read_text()


def test_dead_engine_is_reported_not_waited_for(tmp_path):
    scene = load(None, small_scene_overrides(n=40) + ["engine.command=['false']"])
    with pytest.raises(EngineError, match="exited with code 1"):
        driver.run(scene, tmp_path / "run", progress=Progress(None))


def test_missing_engine_binary(tmp_path):
    scene = load(None, small_scene_overrides(n=40) + ["engine.command=['no-such-liggghts-binary']"])
    with pytest.raises(EngineNotFound, match="no-such-liggghts-binary"):
        driver.run(scene, tmp_path / "run", progress=Progress(None))


def test_cli_run_bad_input_exits_nonzero_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "liggchem", "run", "--out", str(tmp_path / "x"),
                           "--set", "cell.d_min=-1"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "cell.d_min" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()


def test_generation_failure_ends_the_engine_launched_ahead(tmp_path):
    # The engine starts before the specimen is generated; an unreachable void ratio must still
    # leave no LIGGGHTS running and no engine log behind.
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "liggchem", "run", "--out", str(out), "--set", "cell.n_grains=100",
                           "--set", "cell.void_ratio=0.05"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "cell.void_ratio" in proc.stderr and "Traceback" not in proc.stderr
    assert not (out / "log.liggghts").exists()
    ps = subprocess.run(["pgrep", "-f", f"liggghts.*{out}"], capture_output=True, text=True)
    assert ps.stdout.strip() == ""


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143), ("SIGHUP", 129)])
def test_ctrl_c_stops_engine_and_keeps_results(tmp_path, sig, code, stage1_store):
    """Ctrl-C, and what schedulers send at the time limit (SIGTERM, SIGHUP): the engine stops, the
    results are kept and marked interrupted, one line says how to resume."""
    import signal
    import time

    out = tmp_path / "run"
    # the signal comes in the shear stage: its stage 1 may be one another test stored
    args = [sys.executable, "-m", "liggchem", "run", "--out", str(out), "--stage1-cache", str(stage1_store)]
    # 40 % strain takes minutes uninterrupted, so the signal cannot arrive after a natural end
    # (with 5 % the run ended ~2 s after its first chunk and a loaded CI machine lost the race).
    for o in small_scene_overrides(n=150, strain=0.4) + ["shear.chunk_steps=200"]:
        args += ["--set", o]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    import liggchem as lc

    def chunks_on_disk() -> int:  # results.h5 is published atomically: safe to read while it runs
        try:
            return len(lc.Run.open(out).chunks)
        except Exception:  # noqa: BLE001 -- not there yet
            return 0

    while time.monotonic() < deadline and chunks_on_disk() < 2:
        time.sleep(0.2)
    assert chunks_on_disk() >= 2, "the run never reached the shear stage"
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(getattr(signal, sig))
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert ("interrupted" if sig == "SIGINT" else f"interrupted by {sig}") in stderr and "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("liggchem: ")
    with h5py.File(out / "results.h5", "r") as f:
        assert f.attrs["status"] == "interrupted"
        n_chunks = f["chunks/index"].shape[0]
        kept = f["macro/step"][()].tolist()
    rows = macro.read_macro_csv(out / "macro.csv")["step"].tolist()
    assert kept == rows[:len(kept)] and len(rows) - len(kept) <= 200 // 100  # at most the chunk that was cut
    assert n_chunks >= 1
    # no LIGGGHTS left running from this run directory
    ps = subprocess.run(["pgrep", "-f", f"liggghts.*{out}"], capture_output=True, text=True)
    assert ps.stdout.strip() == ""


@pytest.mark.slow
def test_cli_run_with_relative_out_dir(tmp_path):
    args = [sys.executable, "-m", "liggchem", "run", "--quiet", "--out", "rel/run"]
    for o in small_scene_overrides(n=80, strain=0.005):
        args += ["--set", o]
    proc = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "peak q" in proc.stdout
    assert len(macro.read_macro_csv(tmp_path / "rel" / "run" / "macro.csv")) > 0


@pytest.mark.slow
def test_grain_snapshots_feed_liggchem_analyze(tmp_path):
    out = tmp_path / "run"
    scene = load(None, small_scene_overrides(n=120, strain=0.006) + ["output.atoms_every=2"])
    driver.run(scene, out, progress=Progress(None))
    atoms = sorted((out / "dumps").glob("atoms.*.dump"))
    contacts = sorted((out / "dumps").glob("contacts.*.dump"))
    assert len(atoms) == len(contacts) >= 2
    # a mechanical run defines the contact compute only because snapshots were asked for
    assert "pair/gran/local" in (out / "in.setup").read_text()
    proc = subprocess.run([sys.executable, "-m", "liggchem", "analyze", "--run", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = pd.read_csv(out / "analysis" / "summary.csv")
    assert len(summary) == len(atoms)
    assert (summary["Z"] > 2.5).all() and (summary["Z_m"] >= summary["Z"]).all()
