"""The lateral servo of treated MICP runs: its integral gain is raised once, when bonds start to break.

Pure tests of the model's intents (no engine), and an engine test on a small treated cell whose
bonds break: until the first break the run is the one with the contact step's gains throughout,
bit for bit; after it the walls follow the fracturing sample more closely.
"""

import numpy as np
import pandas as pd
import pytest

from conftest import needs_liggghts
from liggchem import macro
from liggchem import scene as sc
from liggchem.chemistry.contract import ChunkData, SetLateralServo, ShearContext
from liggchem.chemistry.micp.model import SERVO_REFERENCE_WIDTH, CementChemistry, bonded_lateral_servo
from liggchem.errors import SceneError
from liggchem.liggghts.intents import translate

MICP = ['chemistry.model="micp"', 'micp.preset="paper"', "micp.chemical_duration=0", "micp.shear_stiffness=false",
        "micp.tensile_strength=1e5"]


def _chain(*extra, n=4, d=1e-3):
    m = CementChemistry(sc.load(None, MICP + list(extra)))
    x = np.column_stack([np.arange(n) * d, np.zeros(n)])
    m.create_bonds(x, np.full(n, d))
    return m


def _chunk(m, step, sigma):
    """After-chunk update of a chain whose bonds carry the tensile stresses ``sigma`` (Pa)."""
    area = 2 * m.radius * m.thickness
    bonds = pd.DataFrame({"bond_type": m.bond_types, "force_N": np.asarray(sigma) * area})
    ctx = ShearContext(m.scene, m.derived, 0, 0.06, 0.03, m.diameters)
    m.servo_width = 1.2 * SERVO_REFERENCE_WIDTH * m.thickness  # wider than the reference (set at shear start)
    return m.after_chunk(ctx, ChunkData(step, bonds=bonds), 1e-4)


def _servos(update):
    return [i for i in update.intents if isinstance(i, SetLateralServo)]


def test_integral_gain_is_raised_once_at_the_first_break_and_kept_on_resume():
    m = _chain()
    vmax, kp, ki = bonded_lateral_servo(m.scene, m.derived, m.servo_dt)
    assert _servos(_chunk(m, 1000, [5e4, 5e4, 5e4])) == []  # no break: the treatment's servo stays
    first = _servos(_chunk(m, 2000, [2e5, 5e4, 5e4]))
    assert first == [SetLateralServo(vmax, kp, 40.0 * ki)]
    assert f"fix_modify left servo/ctrlParam {kp:.10g} {40.0 * ki:.10g} 0" in translate(first).commands
    assert _servos(_chunk(m, 3000, [0.0, 2e5, 5e4])) == []  # once: each ctrlParam resets the integral
    back = _chain()
    back.set_state(m.get_state())
    assert _servos(type("U", (), {"intents": back.resume_intents()})) == first


def test_no_servo_change_without_bonds_or_with_factor_one():
    with pytest.warns(UserWarning, match="no calcite"):
        untreated = _chain("micp.u_m=0")
    assert untreated.n_bonds == 0 and _servos(_chunk(untreated, 1000, [])) == []
    plain = _chain("micp.servo_integral_factor=1")
    assert _servos(_chunk(plain, 1000, [2e5, 2e5, 2e5])) == []
    assert not plain.intact.any()


LOW = ["consolidation.stress=1e5", "shear.confining_stress=1e5", "consolidation.vel_max=0.05",
       "consolidation.rest_ratio=1e-3"]
CELL = ["cell.n_grains=80", "shear.axial_strain_end=0.01", "output.sample_every=100", "output.plots=false",
        "consolidation.check_every=1000", *LOW, "micp.settle_steps=500", "micp.tensile_strength=2e5",
        "micp.shear_strength=2e5"]


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_raised_integral_gain_changes_nothing_before_the_first_break_and_holds_sigma3_after(tmp_path, stage1_store):
    import liggchem as lc

    runs = {}
    for factor in (1, 40):
        # the lookahead's chunks (no bond watch): both runs end their chunks at planned steps
        scene = lc.Scene.load("micp_treated_dense", set=[*CELL, f"micp.servo_integral_factor={factor}",
                                                        "micp.bond_watch=false"])
        lc.run(scene, tmp_path / f"f{factor}", stage1_cache=stage1_store)  # both from one stored state
        runs[factor] = macro.read_macro_csv(tmp_path / f"f{factor}" / "macro.csv")
    plain, raised = runs[1], runs[40]
    n0 = int(plain["bonds_intact"].iloc[0])
    first = int(plain.loc[plain["bonds_intact"] < n0, "step"].iloc[0])  # first row after a break
    before = plain["step"] < first - 100
    assert before.sum() > 10 and (raised["bonds_intact"] < n0).any()
    pd.testing.assert_frame_equal(plain[before].reset_index(drop=True),
                                  raised[raised["step"] < first - 100].reset_index(drop=True), check_exact=True)

    def rms_after(t):
        dev = t.loc[t["step"] >= first, "sigma3_Pa"] / 1e5 - 1.0
        return float(np.sqrt(np.mean(dev**2)))

    assert rms_after(raised) < 0.5 * rms_after(plain)


def test_narrower_cells_get_a_proportionally_smaller_factor():
    m = _chain()
    m.servo_width = 0.5 * SERVO_REFERENCE_WIDTH * m.thickness
    assert m.integral_factor() == pytest.approx(20.0)
    m.servo_width = 0.01 * SERVO_REFERENCE_WIDTH * m.thickness
    assert m.integral_factor() == 1.0  # never below the contact step's gain


def test_the_raise_waits_until_the_given_fraction_of_bonds_has_broken():
    m = _chain("micp.servo_raise_fraction=0.4", n=6)  # 5 bonds: raised when more than 2 have broken
    vmax, kp, ki = bonded_lateral_servo(m.scene, m.derived, m.servo_dt)
    assert _servos(_chunk(m, 1000, [2e5, 2e5, 5e4, 5e4, 5e4])) == []  # 2 of 5 broken: not yet
    assert _servos(_chunk(m, 2000, [0.0, 0.0, 2e5, 5e4, 5e4])) == [SetLateralServo(vmax, kp, 40.0 * ki)]
    assert sc.load(None, MICP).params.servo_raise_fraction == 0.0007  # the paper cell: from 4 of 5281 bonds
    with pytest.raises(SceneError) as info:
        sc.load(None, MICP + ["micp.servo_raise_fraction=1"])
    assert info.value.field == "micp.servo_raise_fraction" and "< 1" in str(info.value)
