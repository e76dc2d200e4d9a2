"""The oedometer on the 3D cuboid (cell.test = "oedometer_3d"): the four lateral walls held, the platen at
sigma_v, settlement growing with calcite dissolution (real LIGGGHTS, a 200-grain cuboid)."""

import numpy as np
import pytest

from conftest import needs_liggghts
import liggchem as lc

pytestmark = [pytest.mark.engine, needs_liggghts]

SETS = ["cell.test='oedometer_3d'", "cell.void_ratio=0.9", "consolidation.rest_ratio=1e-3", "cell.n_grains=200", "output.plots=false",
        "consolidation.check_every=1000", "numerics.n_classes=8", "creep.tolerance=0.08", "creep.check_every=500",
        "creep.duration=8.5e6", "creep.max_relax_steps=50000",
        "creep.first_step=3e4"]  # the first steps at the default duration * 1e-4 = 850 s settle ~10 nm each: skipped


@pytest.mark.slow
def test_oedometer_3d_walls_held_and_settlement_grows(tmp_path):
    scene = lc.Scene.load("oedometer", set=SETS)
    run = lc.run(scene, tmp_path / "run")
    assert run.status == "finished"
    t = run.creep
    assert (t["n_atoms"] == 200).all() and np.isfinite(t["eps_a"]).all()
    assert t["lateral_drift"].max() < 1e-9                      # x and y walls rigid
    assert np.isfinite(t["depth_m"]).all()                       # the cuboid has a depth
    assert (t["sigma_v_error"][t["relaxed"] == 1] < 1e-3).all()
    assert (t["relaxed"] == 1).mean() >= 0.9
    assert 0.3 < run.attrs_of("creep")["K0_loaded"] < 1.0 and run.attrs_of("creep")["eps_a_loading"] > 0
    eps = t["eps_a"].to_numpy()
    assert eps[-1] > 1e-3 and np.all(np.diff(eps) > -1e-6)
    assert t["coordination"].iloc[0] > 4.0                      # sphere contacts in 3D
    assert t["t_chem_s"].iloc[-1] == pytest.approx(8.5e6, rel=1e-12)
