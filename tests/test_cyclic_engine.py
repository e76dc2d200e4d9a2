"""The cyclic constant-volume test in real LIGGGHTS on 150-grain cells (200 in 3D; docs/cyclic.md): the area (2D)
or volume (3D) held, r_u rising cycle by cycle to liquefaction in a loose untreated cell and N_L
recorded, the extremes of CSR (tiny: max_cycles, N_L none; beyond the static strength: liquefied in
the first half-cycle), MICP-cemented against uncemented at the same CSR, dissolution raising r_u, the
command line, and the other loading modes: strain control (2D triangular, 3D sinusoidal) and the
sinusoidal stress waveform.

The loose cells here load at cyclic.inertial_number = 1e-3, the bound of the field, to keep the module
short: their wall stresses fluctuate by about +-10 % of p', so the turns overshoot q_cyc by up to
~35 % (at the default 1e-4 by < 1 %: benchmarks/cyclic_csr.py); the assertions allow for it.
"""

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import liggchem as lc
from conftest import kill_run, needs_liggghts
from liggchem import checkpoints as ckpt
from liggchem.chemistry.micp.model import NoBondsWarning

pytestmark = [pytest.mark.engine, pytest.mark.slow, needs_liggghts]
ROOT = Path(__file__).resolve().parents[1]
SMALL = {"cell.n_grains": 150, "output.plots": False, "consolidation.check_every": 1000,
         "consolidation.rest_ratio": 1e-3, "consolidation.friction": 0.23, "cyclic.inertial_number": 1e-3}
LOOSE = {**SMALL, "cell.test": "cyclic"}
LIQUEFYING = {**LOOSE, "cyclic.csr": 0.12, "cyclic.max_cycles": 30, "output.checkpoint_every": 3}


@pytest.fixture(scope="module")
def cache(stage1_store):
    """The session's stage-1 store (conftest.stage1_store): the loose MICP cells here consolidate as the
    cyclic set's test in test_experiments does, once for both."""
    return stage1_store


def _run(tmp_path_factory, cache, base, values, name):
    return lc.run(lc.Scene.load(base, set=values), tmp_path_factory.mktemp(name) / "run", stage1_cache=cache)


def _finite(table):
    numeric = table.drop(columns=["complete"]).to_numpy(dtype=float)
    return bool(np.isfinite(numeric).all())


@pytest.fixture(scope="module")
def loose(tmp_path_factory, cache):
    return _run(tmp_path_factory, cache, "default", LIQUEFYING, "loose")


def test_a_loose_cell_builds_r_u_cycle_by_cycle_to_liquefaction_at_constant_area(loose):
    run = loose
    t, s = run.table, run.summary
    assert run.status == "finished" and _finite(t)
    assert s["liquefied"] == 1 and s["criterion"] in ("r_u", "strain") and 1 <= s["N_L"] < 30
    assert s["N_L"] in (t["cycle"].iloc[-1] - 0.5, t["cycle"].iloc[-1])  # in the compression or the extension
    complete = t[t["complete"] == 1]
    assert len(complete) >= 2
    ru = complete["r_u"].to_numpy()
    assert ru[-1] > ru[0] + 0.1 and np.mean(np.diff(ru) > 0) >= 0.6  # r_u builds up, cycle by cycle
    assert t["r_u"].iloc[-1] >= 0.95 or t["eps_a_da"].iloc[-1] >= 0.05
    # constant area: planned exactly at the segment ends, within every segment second order in its strain
    assert s["worst_area_deviation"] < 1e-7 and s["worst_sample_eps_vol"] < 1e-5
    assert s["turn_overshoot"] < 0.5  # at inertial number 1e-3 (module docstring)
    assert set(run.test.stage.figures(run)) == {"cyclic", "cyclic_ru"}


def test_a_tiny_csr_stops_at_max_cycles_with_no_n_l_and_no_nan(tmp_path_factory, cache):
    run = _run(tmp_path_factory, cache, "default", {**LOOSE, "cyclic.csr": 1e-3, "cyclic.max_cycles": 2}, "tiny")
    t, s = run.table, run.summary
    assert s["liquefied"] == 0 and s["criterion"] == "max_cycles" and math.isnan(s["N_L"])
    assert len(t) == 2 and (t["complete"] == 1).all() and _finite(t)
    assert t["r_u_max"].max() < 0.05 and t["eps_a_da"].max() < 1e-3


def test_a_csr_beyond_the_static_strength_liquefies_in_the_first_half_cycle(tmp_path_factory, cache):
    run = _run(tmp_path_factory, cache, "default", {**LOOSE, "cyclic.csr": 0.95, "cyclic.max_cycles": 3}, "high")
    t, s = run.table, run.summary
    assert s["liquefied"] == 1 and s["N_L"] == 0.5 and _finite(t)
    assert t["q_max_Pa"].iloc[-1] < s["q_cyc_Pa"]  # q never reached q_cyc: the cell failed before the turn


def test_the_3d_cell_keeps_its_volume(tmp_path_factory, cache):
    values = {**SMALL, "cell.test": "cyclic_3d", "cell.n_grains": 200, "cyclic.csr": 0.1, "cyclic.max_cycles": 1}
    run = _run(tmp_path_factory, cache, "triaxial_3d", values, "cuboid")
    t, s = run.table, run.summary
    assert run.status == "finished" and run.test.dim == 3 and _finite(t) and len(t) >= 1
    assert s["worst_area_deviation"] < 1e-7 and s["worst_sample_eps_vol"] < 1e-5
    assert t["q_max_Pa"].iloc[0] > 0.5 * s["q_cyc_Pa"] and t["q_min_Pa"].iloc[0] < 0


def test_an_micp_cemented_cell_outlasts_the_uncemented_one_at_the_same_csr(tmp_path_factory, cache):
    """The MICP scenes' loose cell at 100 kPa consolidated with the shear's friction, through the MICP
    model's two sessions: uncemented (U_m = 0) it liquefies within the first cycle at CSR 0.1 (its
    undrained strength, q ~ 3 kPa, is below q_cyc: flow liquefaction, as the same cell without a
    chemistry model: docs/cyclic.md); cemented (3.5 d at 10 mM/h) it stays far from it (r_u < 0.05 in 10
    cycles up to CSR 0.3 on two seeds: benchmarks/results/cyclic_csr.md)."""
    values = {**SMALL, "cell.test": "cyclic", "cyclic.csr": 0.1, "cyclic.inertial_number": 1e-4}
    with pytest.warns(NoBondsWarning, match="no calcite"):  # the untreated scene says it is untreated
        bare = _run(tmp_path_factory, cache, "micp_untreated_loose", {**values, "cyclic.max_cycles": 3}, "bare")
    treated = _run(tmp_path_factory, cache, "micp_treated_loose", {**values, "cyclic.max_cycles": 3}, "treated")
    assert bare.summary["liquefied"] == 1 and bare.summary["N_L"] <= 2
    assert treated.summary["liquefied"] == 0 and treated.table["r_u_max"].max() < 0.5
    assert treated.table["bonds_intact"].iloc[-1] > 0 and bare.table["bonds_intact"].iloc[-1] == 0


def test_a_run_killed_after_a_checkpoint_resumes_to_its_end(loose, cache, tmp_path):
    """SIGKILL after a cyclic checkpoint, then liggchem run --resume: the cycles up to the checkpoint
    are the uninterrupted run's bit for bit, cyclic.csv and /cyclic hold each cycle once, and the
    resumed run liquefies near the uninterrupted run's N_L (after a restart the trajectory differs)."""
    out = tmp_path / "killed"
    (tmp_path / "scene.toml").write_text(loose.scene.to_toml())
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [sys.executable, "-m", "liggchem", "run", str(tmp_path / "scene.toml"), "--out", str(out), "--quiet",
            "--stage1-cache", str(cache)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, env=env)
    manifest = out / ckpt.MANIFEST
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and not manifest.exists():
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            time.sleep(0.05)
        assert manifest.exists(), "no cyclic checkpoint within 120 s"
        kill_run(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    step = json.loads(manifest.read_text())["step"]
    done = subprocess.run([sys.executable, "-m", "liggchem", "run", "--resume", str(out), "--quiet"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    resumed = lc.Run.open(out)
    t, ref = resumed.table, loose.table
    csv = pd.read_csv(out / "cyclic.csv")
    assert resumed.status == "finished" and len(csv) == len(t) and (csv["cycle"].to_numpy() == t["cycle"].to_numpy()).all()
    assert t["cycle"].tolist() == list(range(1, len(t) + 1))  # each cycle once, none missing
    before = t[t["step"] <= step]
    assert len(before) >= 1 and (before.to_numpy() == ref.iloc[:len(before)].to_numpy()).all()
    s = resumed.summary
    assert s["liquefied"] == 1 and abs(s["N_L"] - loose.summary["N_L"]) <= max(2.0, 0.5 * loose.summary["N_L"])
    assert s["worst_area_deviation"] < 1e-7


def _dissolving(acceleration: float) -> dict:
    from liggchem.scene import read_raw

    raw, _ = read_raw("dissolution_calcite_stress")
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    raw["dissolution"].pop("chemical_duration")  # the cyclic stage's clock: chemical s per mechanical s
    raw["dissolution"]["acceleration"] = acceleration
    return raw


def test_dissolution_at_constant_volume_raises_r_u_as_the_grains_degrade(tmp_path_factory, cache):
    """Calcite dissolving (stress law) in a dense cell cycled at CSR 0.1: Phi grows chunk by chunk and
    p' relaxes at constant area (r_u 0.05 -> 0.25 in 4 cycles, measured), while the same cell with a
    chemical clock 1e7 times slower keeps r_u near zero."""
    values = {"cell.test": "cyclic", "cell.n_grains": 150, "output.plots": False, "consolidation.check_every": 1000,
              "numerics.n_classes": 8, "cyclic.csr": 0.1, "cyclic.max_cycles": 4, "cyclic.inertial_number": 1e-3,
              "shear.chunk_steps": 200}
    fast = lc.run(lc.Scene.load(_dissolving(3e10), set=values), tmp_path_factory.mktemp("diss") / "run",
                  stage1_cache=cache)
    slow = lc.run(lc.Scene.load(_dissolving(3e3), set=values), tmp_path_factory.mktemp("diss_slow") / "run",
                  stage1_cache=cache)
    f, w = fast.table, slow.table
    assert _finite(f) and _finite(w) and len(f) == len(w) == 4
    assert f["mean_phi"].is_monotonic_increasing and f["mean_phi"].iloc[-1] > 0.05
    assert w["mean_phi"].iloc[-1] < 1e-3
    assert f["r_u"].iloc[-1] > 0.1 and f["r_u"].iloc[-1] > 5 * max(w["r_u"].iloc[-1], 0.01)
    assert fast.summary["worst_area_deviation"] < 1e-7


def test_the_command_line_runs_the_shipped_scene(tmp_path, cache):
    out = tmp_path / "cli"
    cmd = [sys.executable, "-m", "liggchem", "run", str(ROOT / "scenes" / "cyclic.toml"), "--out", str(out),
           "--quiet", "--stage1-cache", str(cache), *(f"--set={k}={v}" for k, v in {
               "cell.n_grains": 150, "output.plots": "false", "consolidation.check_every": 1000,
               "consolidation.rest_ratio": 1e-3, "cyclic.csr": 0.12, "cyclic.max_cycles": 1, "cyclic.inertial_number": 1e-3}.items())]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "cyclic CSR 0.12" in done.stdout
    assert (out / "cyclic.csv").exists() and lc.Run.open(out).summary["cycles"] == 1


def test_strain_control_cycles_the_axial_strain_between_the_amplitudes_at_constant_area(tmp_path_factory, cache):
    """cyclic.control = 'strain' (the triangular waveform in 2D, with a checkpoint every two chunks: a
    set-up between segments; the sinusoidal one in the 3D cuboid): the turns land on +-amp to ~1e-11
    (the wall heights planned, each wall's first step at the velocity in force compensated), eps_a stays
    within +-amp in every sample, the area (volume) holds to round-off at the segment ends, q is
    recorded per cycle, and the loose cell's r_u rises from cycle to cycle (measured 0.07 -> 0.18 at amp
    3e-3: docs/cyclic.md). The strain criterion is not checked (the double amplitude is imposed)."""
    amp = 3e-3
    values = {**LOOSE, "cyclic.control": "strain", "cyclic.strain_amplitude": amp, "cyclic.max_cycles": 2,
              "shear.chunk_steps": 500, "output.checkpoint_every": 2}
    run = _run(tmp_path_factory, cache, "default", values, "strain")
    t, s = run.table, run.summary
    assert run.status == "finished" and _finite(t) and len(t) == 2 and (t["complete"] == 1).all()
    assert s["control"] == "strain" and s["criterion"] == "max_cycles" and math.isnan(s["N_L"])
    assert s["turn_strain_error"] < 1e-9 and math.isnan(s["turn_overshoot"]) and math.isnan(s["q_cyc_Pa"])
    assert np.allclose(t["eps_a_max"], amp, rtol=1e-6) and np.allclose(t["eps_a_min"], -amp, rtol=1e-6)
    assert np.abs(run.macro["eps_axial"]).max() <= amp * (1 + 1e-9)
    assert s["worst_area_deviation"] < 1e-11 and s["worst_sample_eps_vol"] < 1e-5
    assert (t["q_max_Pa"] > 0).all() and (t["q_min_Pa"] < 0).all() and s["q_amplitude_last_Pa"] > 0
    assert t["r_u"].iloc[1] > t["r_u"].iloc[0] > 0.02
    sine = _run(tmp_path_factory, cache, "triaxial_3d", {**SMALL, "cell.test": "cyclic_3d", "cell.n_grains": 200,
                "cyclic.control": "strain", "cyclic.waveform": "sinusoidal", "cyclic.strain_amplitude": 2e-3,
                "cyclic.max_cycles": 1}, "strain_3d")
    t3, s3 = sine.table, sine.summary
    assert sine.status == "finished" and sine.test.dim == 3 and _finite(t3) and len(t3) == 1
    assert s3["turn_strain_error"] < 1e-9 and s3["worst_area_deviation"] < 1e-11 and s3["waveform"] == "sinusoidal"
    assert np.abs(sine.macro["eps_axial"]).max() <= 2e-3 * (1 + 1e-9)


def test_the_sinusoidal_stress_waveform_reaches_its_turns_with_the_platens_slowing_as_a_sine(tmp_path_factory,
                                                                                            cache):
    """cyclic.waveform = 'sinusoidal' under stress control: the platens' speed follows v_top sqrt(1 -
    (q/q_cyc)^2) (sample by sample, correlation 0.84 measured; the triangular waveform's trapezoid 0.51),
    the turns reach +-q_cyc within the module's overshoot allowance at inertial number 1e-3, and the area
    holds as with the triangular waveform."""
    run = _run(tmp_path_factory, cache, "default", {**LOOSE, "cyclic.csr": 0.12, "cyclic.max_cycles": 2,
                                                     "cyclic.waveform": "sinusoidal"}, "sine")
    t, s, m = run.table, run.summary, run.macro
    assert run.status == "finished" and _finite(t) and s["waveform"] == "sinusoidal"
    complete = t[t["complete"] == 1]
    assert len(complete) >= 1 and (complete["q_max_Pa"] >= s["q_cyc_Pa"]).all()
    assert (complete["q_min_Pa"] <= -s["q_cyc_Pa"]).all() and s["turn_overshoot"] < 0.5
    assert s["worst_area_deviation"] < 1e-7 and s["worst_sample_eps_vol"] < 1e-5
    x = (m["q_Pa"] / s["q_cyc_Pa"]).to_numpy()
    speed = np.abs(np.diff(m["eps_axial"].to_numpy()) / np.diff(m["time_mech_s"].to_numpy()))
    shape = np.sqrt(np.clip(1 - (0.5 * (x[1:] + x[:-1])) ** 2, 0, 1))
    assert np.corrcoef(speed, shape)[0, 1] > 0.7
