"""Kill -9 and resume of a treated MICP run after its bonds have started to break.

At the first break the model raises the lateral servo's integral gain
(``micp.servo_integral_factor``); a resume must re-seed the servo's integral with the gain then in
force, not the deck's. Seeded with the deck's gain, the walls get a kick of factor times the
wall's speed on the first steps after the restart and the curve leaves the uninterrupted one at
once. Metric as in test_checkpoint.py, over a shorter window: a fracturing cemented sample is
far more chaotic than a granular one (the resumed curve is 6-8 % off within 0.6 % of strain
whatever the seed), and the kick shows at once. Measured on this cell (checkpoint at step 3498):
seeded with the gain in force, max |dq| / max q = 1.9 % and max |d eps_v| / eps_a = 0.13 % over
0.1 % of strain after the checkpoint; seeded with the deck's gain (the defect), 14.4 % and 0.9 %.
"""

import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import h5py
import pytest

from conftest import needs_liggghts
from test_checkpoint import assert_contiguous, cli_args, curve_deviation, kill_after_checkpoint
from test_micp_servo import CELL as SERVO_CELL
from liggchem import macro

SHORT = 0.001
"""Axial strain after the checkpoint over which the curves are compared."""
SCENE = "micp_treated_dense"
# the small treated cell of test_micp_servo (80 grains, bonds of 200 kPa): the first break comes
# near step 2800 (chunk 3-4), the checkpoint of chunk 5 after it
CELL = [*SERVO_CELL, "output.checkpoint_every=5", "micp.bond_watch=true"]
"""With the bond watch: the first chunk after the resume is watched too (after the servo's re-seeding),
as the uninterrupted run's was; a resume without the watch is tests/test_mpi.py's MICP case."""


@pytest.mark.slow
@needs_liggghts
@pytest.mark.engine
def test_treated_run_killed_after_the_servo_raise_resumes_to_the_uninterrupted_curve(tmp_path, stage1_store):
    scene, overrides = SCENE, CELL
    store = ("--stage1-cache", str(stage1_store))  # the reference and the killed run: one consolidation
    with ThreadPoolExecutor(1) as pool:
        ref = pool.submit(subprocess.run, cli_args(tmp_path / "ref", overrides, scene, *store), capture_output=True,
                          text=True, timeout=300)
        manifest = kill_after_checkpoint(tmp_path / "cut", overrides, index=5, scene=scene, extra=store)
        done = ref.result()
    assert done.returncode == 0, done.stderr[-2000:]
    shutil.copytree(tmp_path / "cut", tmp_path / "killed")
    resumed = subprocess.run([sys.executable, "-m", "liggchem", "run", "--quiet", "--resume", str(tmp_path / "cut")],
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    with h5py.File(tmp_path / "ref" / "results.h5", "r") as f:
        raised = [n for n in f["chemistry"].attrs if "servo" in n]
        assert f["chemistry"].attrs["servo_integral_factor"] > 1, raised
    with h5py.File(tmp_path / "cut" / "results.h5", "r") as f:
        bias = f["checkpoints"].attrs.get("servo_seed_bias")
    assert bias is not None, "the resume seeded no servo integral"
    every = int(macro.read_macro_csv(tmp_path / "ref" / "macro.csv")["step"].diff().iloc[1])
    ref_t = assert_contiguous(tmp_path / "ref", every)
    res_t = assert_contiguous(tmp_path / "cut", every)
    before = ref_t["step"].to_numpy() <= manifest["step"]
    assert res_t[before].equals(ref_t[before])
    eps_ck = ref_t["eps_axial"][before].iloc[-1]
    window = (~before) & (ref_t["eps_axial"].to_numpy() <= eps_ck + SHORT)
    dq, dv = curve_deviation(ref_t, res_t, window)
    print(f"\nmicp treated: checkpoint at step {manifest['step']}: max|dq|/max q = {100 * dq:.3f} %, "
          f"max|d eps_v|/eps_a = {100 * dv:.3f} % within {SHORT} axial strain after it; seed bias {bias}")
    assert dq < 0.05 and dv < 0.005
