"""Tiny smoke versions of the benchmark scripts: they run end to end and write their tables.

These are not timings (nothing here gates on wall time); the real runs and their numbers are in
benchmarks/RESULTS.md.
"""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from conftest import needs_liggghts

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
STAGE1 = ["--set", "consolidation.check_every=1000", "--set", "consolidation.max_steps=3000",
          "--set", "output.plots=false"]
"""A stage 1 of at most 3000 steps (the smoke runs need a packing, not a converged one), and no figures of
each run (each would import matplotlib and draw: ~2 s of a 3 s run here; the scripts draw their own)."""
TINY = ["--set", "cell.n_grains=80", "--set", "shear.axial_strain_end=0.004", *STAGE1]

pytestmark = [pytest.mark.engine, needs_liggghts]


def run(script, *args, tmp):
    proc = subprocess.run([sys.executable, str(BENCH / script), "--work", str(tmp / "work"),
                           "--results", str(tmp / "res"), *args], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return tmp / "res"


@pytest.mark.slow
def test_accuracy_smoke(tmp_path):
    res = run("accuracy.py", "--quick", *TINY, tmp=tmp_path)
    table = pd.read_csv(res / "accuracy.csv")
    assert set(table["law"]) == {"stress"}
    ref = table[table["knob"] == "reference"]
    assert (ref["err_final_phi"] == 0).all()
    assert (table["err_final_phi"] >= 0).all() and (res / "accuracy_stress.png").exists()


@pytest.mark.slow
def test_scale_and_parallel_smoke(tmp_path):
    res = run("scale.py", "--sizes", "200", "--chunks", "2", "--chunk-steps", "300", *STAGE1, tmp=tmp_path)
    scale = pd.read_csv(res / "scale.csv")
    assert scale["contacts"].iloc[0] > 100 and scale["parse_s"].iloc[0] > 0
    res = run("parallel.py", "--sizes", "120", "--strain", "0.003", *STAGE1, tmp=tmp_path / "p")
    par = pd.read_csv(res / "parallel.csv")
    # the two curves are compared at the same strain (stage 1 may end one check apart: round-off, then chaos)
    assert par["wall_np2_s"].iloc[0] > 0 and 0 <= par["max_dq_rel"].iloc[0] < 1 and np.isfinite(par["max_deps_v"].iloc[0])


@pytest.mark.slow
def test_overhead_smoke(tmp_path):
    res = run("overhead.py", "--repeat", "1", "--set", "cell.n_grains=80", "--set", "shear.axial_strain_end=0.004",
              *STAGE1, tmp=tmp_path)
    table = pd.read_csv(res / "overhead.csv")
    assert {"a_hand", "b_codriven_none", "c_codriven_calcite"} <= set(table["variant"])
    assert "(b)/(a)" in (res / "overhead.md").read_text()


@pytest.mark.slow
def test_accuracy_micp_smoke(tmp_path):
    # a converged stage 1 (an unconverged one is not stored, and the runs share the stored one), from a
    # denser generated specimen: 21,000 steps at 100 kPa instead of 56,000
    micp_tiny = ["--set", "cell.n_grains=80", "--set", "cell.void_ratio=0.3", "--set", "output.plots=false",
                 "--set", "consolidation.check_every=1000",
                 "--set", "consolidation.rest_ratio=1e-3", "--set", "micp.settle_steps=500"]
    res = run("accuracy_micp.py", "--quick", "--strain", "0.004", *micp_tiny, tmp=tmp_path)
    table = pd.read_csv(res / "accuracy_micp.csv")
    assert set(table["release"]) == {0, 500} and (table["knob"] == "reference").sum() == 1
    for chunk in (250, 1000):  # fixed chunks really are fixed (the MICP scenes check adaptively)
        with h5py.File(tmp_path / "work" / f"chunk{chunk}" / "results.h5") as f:
            lengths = f["chunks/step_end"][()] - f["chunks/step_start"][()]
        assert len(lengths) > 1 and np.all(lengths[:-1] == chunk)
    ref = table[table["knob"] == "reference"].iloc[0]
    assert ref["err_peak_q"] == 0 and (table["err_peak_q"] >= 0).all()
    assert (table["peak_q"] > 0).all() and (res / "accuracy_micp.png").exists()
    caches = list((tmp_path / "work" / "stage1-cache").iterdir())
    assert len(caches) == 1  # every run started from the one consolidation
