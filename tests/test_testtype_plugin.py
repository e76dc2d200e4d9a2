"""The test-type contract, proven by a test type that lives outside liggchem (docs/examples/isotropic.py):
isotropic compression and unloading, registered in-process and by the entry point of another
distribution (a ``*.dist-info`` on the path of a child process running the command line).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import liggchem as lc
from conftest import needs_liggghts
from liggchem import testtypes

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
SMALL = {"cell.n_grains": 150, "cell.test": "isotropic", "isotropic.levels_per_decade": 2,
         "isotropic.stress_max": 4e6, "isotropic.stress_min": 7e5,
         "consolidation.rest_ratio": 1e-3, "consolidation.check_every": 1000}
"""The 150-grain cell, consolidated at a tenfold looser rest (the subject is the test type after stage 1)."""


@pytest.fixture
def isotropic(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    import isotropic

    lc.register_test(isotropic.TEST, replace=True)
    yield isotropic
    testtypes.unregister("isotropic")


def test_an_unregistered_test_type_is_refused_by_name():
    with pytest.raises(lc.SceneError, match="cell.test") as info:
        lc.Scene.load("default", set={"cell.test": "isotropic"})
    assert "'biaxial'" in str(info.value) and "liggchem.tests" in str(info.value)


def test_the_registered_test_type_brings_its_section_and_checks(isotropic):
    scene = lc.Scene.load("default", set=SMALL)
    assert isinstance(scene.test_params, isotropic.Isotropic) and scene.test_params.stress_max == 4e6
    assert "isotropic" in lc.test_types() and scene.testtype is isotropic.TEST
    assert "[isotropic]" in scene.to_toml() and lc.Scene.load(scene.to_dict()) == scene
    with pytest.raises(lc.SceneError, match="isotropic.stress_min"):
        lc.Scene.load("default", set={**SMALL, "isotropic.stress_min": 5e6})
    with pytest.raises(lc.SceneError, match="chemistry.model"):
        lc.Scene.load("dissolution_calcite_stress", set={**SMALL, "chemistry.model": "dissolution"})
    with pytest.raises(lc.SceneError, match=r"no \[isotropic\] section"):
        lc.Scene.load("default", set={"isotropic.stress_max": 4e6})  # the section of a test not selected
    # the levels: geometric, each branch ending at its end stress
    levels = isotropic.schedule(1e6, scene.test_params)
    assert [(round(p), b) for p, b in levels] == [(2000000, 1), (4000000, 1), (1673320, -1), (700000, -1)]


def _check_isotropic_run(run: "lc.Run", stress_max: float, stress_min: float) -> None:
    t = run.table
    assert run.status == "finished" and run.test.name == "isotropic" and run.problems == []
    load, unload = t[t["branch"] == 1], t[t["branch"] == -1]
    assert len(load) >= 2 and len(unload) >= 2 and t["level"].tolist() == list(range(len(t)))
    assert load["p_target_Pa"].iloc[-1] == pytest.approx(stress_max) and unload["p_target_Pa"].iloc[-1] == \
        pytest.approx(stress_min)
    rest = t[t["at_rest"] == 1]
    assert len(rest) == len(t), t  # every level found rest within its tolerance
    assert np.allclose(rest["p_Pa"], rest["p_target_Pa"], rtol=0.01)
    # compression densifies, unloading rebounds less than it compressed: e - log p' hysteresis
    assert np.all(np.diff(t["void_ratio"].iloc[:len(load) + 1]) < 0)
    assert np.all(np.diff(unload["void_ratio"]) > 0)
    e_unload_at_start = unload["void_ratio"].iloc[-1]
    assert e_unload_at_start < t["void_ratio"].iloc[0] + 0.01
    s = run.summary
    assert s["compression_index"] > s["swelling_index"] > 0
    assert set(run.plot()) == {"e_logp"}


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_the_external_test_type_runs_end_to_end_in_process(isotropic, tmp_path):
    run = lc.run(lc.Scene.load("default", set=SMALL), tmp_path / "iso")
    _check_isotropic_run(run, 4e6, 7e5)
    assert (tmp_path / "iso" / "isotropic.csv").exists() and (tmp_path / "iso" / "plots" / "e_logp.png").exists()
    print(f"\n{run}: C_c {run.summary['compression_index']:.4f}, C_s {run.summary['swelling_index']:.4f}")


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_an_entry_point_of_another_distribution_registers_the_test_type(tmp_path):
    site = tmp_path / "site"
    (site / "iso_plugin-0.1.dist-info").mkdir(parents=True)
    shutil.copy(EXAMPLES / "isotropic.py", site / "isotropic.py")
    (site / "iso_plugin-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: iso-plugin\n"
                                                                "Version: 0.1\n")
    (site / "iso_plugin-0.1.dist-info" / "entry_points.txt").write_text(
        "[liggchem.tests]\nisotropic = isotropic:TEST\nisotropic_3d = isotropic:TEST_3D\n")
    scene = tmp_path / "iso.toml"
    scene.write_text('name = "iso"\n[cell]\nn_grains = 150\ntest = "isotropic"\n[output]\nplots = false\n'
                     '[consolidation]\nrest_ratio = 1e-3\ncheck_every = 1000\n'
                     '[isotropic]\nlevels_per_decade = 2\nstress_max = 4e6\nstress_min = 7e5\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), *sys.path])}
    check = subprocess.run([sys.executable, "-m", "liggchem", "check", str(scene)], capture_output=True, text=True,
                           env=env, timeout=120)
    assert check.returncode == 0 and "scene 'iso' is valid" in check.stdout, check.stderr
    proc = subprocess.run([sys.executable, "-m", "liggchem", "run", str(scene), "--out", str(tmp_path / "run"),
                           "--quiet"], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "isotropic:" in proc.stdout and "C_c" in proc.stdout  # the stage's own summary line
    sys.path.insert(0, str(site))
    try:
        lc.register_test(__import__("isotropic").TEST, replace=True)
        _check_isotropic_run(lc.Run.open(tmp_path / "run"), 4e6, 7e5)
    finally:
        testtypes.unregister("isotropic")
        sys.path.remove(str(site))
        sys.modules.pop("isotropic", None)
