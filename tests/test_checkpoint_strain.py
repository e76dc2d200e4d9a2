"""Checkpoints at fixed strains: a run's trajectory no longer depends on its chunk lengths.

A checkpoint perturbs the trajectory at round-off level (LIGGGHTS' write_restart re-initialises
the system, so the next run needs a full set-up), and the packing's chaos amplifies it; taken
every N chunks, checkpoints of runs with other chunk lengths fall on other steps. Taken at
fixed strains (output.checkpoint_strain), the chunks end there and the runs stay identical."""

import json

import pytest

import liggchem as lc
from conftest import needs_liggghts

pytestmark = [pytest.mark.engine, needs_liggghts]

BASE = {"cell.n_grains": 300, "shear.axial_strain_end": 0.02, "output.plots": False,
        "output.checkpoint_strain": 0.005, "consolidation.rest_ratio": 1e-3, "consolidation.check_every": 1000}


@pytest.mark.slow
def test_runs_that_differ_only_in_their_chunks_are_bit_identical(tmp_path):
    store = tmp_path / "store"
    macros = {}
    for chunk in (500, 700):
        run = lc.run(lc.Scene.load("default", set={**BASE, "shear.chunk_steps": chunk}), tmp_path / f"c{chunk}",
                     stage1_cache=store)
        macros[chunk] = (run.path / "macro.csv").read_text()
        manifest = json.loads((run.path / "checkpoint.json").read_text())
        steps = run.chunks["step_end"].tolist()
        assert manifest["step"] in steps  # a chunk ended at the checkpoint
        strain = (manifest["step"] - run.chunks["step_start"].iloc[0]) * run.attrs["timestep_s"] * \
            run.attrs["strain_rate_per_s"]
        assert strain == pytest.approx(0.015, abs=2 * run.attrs["timestep_s"] * run.attrs["strain_rate_per_s"])
    assert macros[500] == macros[700]
