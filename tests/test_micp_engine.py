"""Engine tests of MICP cementation: a two-grain bond, and small cells (80 grains) at 100 kPa."""

import time

import h5py
import numpy as np
import pytest

from liggchem.chemistry.contract import DataRequest
from liggchem.liggghts import chunkdata
from liggchem.liggghts.intents import translate

from conftest import needs_liggghts, small_scene_overrides
from liggchem import macro
from liggchem import driver
from liggchem.liggghts import dumps
from liggchem.liggghts.data import bonds_section_rows
from liggchem.chemistry.micp import kinetics as kin
from liggchem.chemistry.micp.model import CementChemistry, NoBondsWarning
from liggchem.liggghts.protocol import BOND_SNAPSHOT
from liggchem.pipeline.progress import Progress
from liggchem.liggghts.engine import Engine, Profile
from liggchem.scene import load
from liggchem.specimen import Specimen
from liggchem.liggghts.data import write_data

pytestmark = [pytest.mark.engine, needs_liggghts]
SLOW_FIXTURES = ("treated", "untreated",)
"""Module fixtures that run the engine for longer than a few seconds: their tests are slow (conftest.py)."""

LOW_STRESS = ["consolidation.stress=1e5", "shear.confining_stress=1e5", "consolidation.vel_max=0.05",
              "consolidation.rest_ratio=1e-3"]
MICP = ['chemistry.model="micp"', "micp.chemical_duration=0", "micp.settle_steps=500",
        'micp.preset="paper"']  # the paper's bonds: strong enough to hold the cell well past its peak
BASE = small_scene_overrides(n=80, strain=0.006) + LOW_STRESS


def _run(tmp_path_factory, name, extra, base=BASE, store=None):
    """``store``: a stage-1 store (the session's, conftest.stage1_store) for runs whose subject is not stage 1."""
    scene = load(None, base + extra)
    out = tmp_path_factory.mktemp(name) / "run"
    t0 = time.monotonic()
    summary = driver.run(scene, out, progress=Progress(None), stage1_cache=store)
    return scene, summary, out, time.monotonic() - t0


@pytest.fixture(scope="module")
def treated(tmp_path_factory, stage1_store):
    return _run(tmp_path_factory, "treated", MICP, store=stage1_store)


@pytest.fixture(scope="module")
def untreated(tmp_path_factory, stage1_store):
    with pytest.warns(NoBondsWarning, match="no calcite"):
        return _run(tmp_path_factory, "untreated", MICP + ["micp.u_m=0"], store=stage1_store)


TWO = """units si
atom_style hybrid granular molecular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
bond_style harmonic
read_data two.data
include bond_coeffs.in
neighbor 1e-4 bin
neigh_modify delay 0
fix m_kn all property/global kn peratomtypepair 1 4.6e5
fix m_kt all property/global kt peratomtypepair 1 4.6e5
fix m_gn all property/global gamman peratomtypepair 1 0
fix m_gt all property/global gammat peratomtypepair 1 0
fix m_mu all property/global coefficientFriction peratomtypepair 1 0.23
pair_style gran model hooke/stiffness tangential history
pair_coeff * *
fix integrate all nve/sphere
fix hold all setforce 0 0 0
timestep 1e-7
group b id 2
velocity b set 0.01 0 0
compute lgc_pl all property/local batom1 batom2 btype
compute lgc_bl all bond/local dist force
compute pgl all pair/gran/local id force_normal delta
"""


def test_bond_holds_in_tension_breaks_at_strength_and_stays_broken(tmp_path):
    scene = load(None, MICP + ["micp.tensile_strength=1e5", "micp.shear_stiffness=false"])
    m = CementChemistry(scene)
    x = np.array([[0.0, 0.0], [1.0e-3, 0.0]])
    d = np.full(2, 1e-3)
    m.create_bonds(x, d)
    assert m.n_bonds == 1
    spec = Specimen(x, d, 2e-3, 2e-3, 1)
    (tmp_path / "two.data").write_text(write_data(spec, 2650.0, 1, 1, ((-5e-3, 5e-3),) * 3, molecular=True,
                                                  bonds=bonds_section_rows(m.pairs.i, m.pairs.j), n_bond_types=1))
    (tmp_path / "bond_coeffs.in").write_text("\n".join(translate([m.bond_coeffs()]).commands) + "\n")
    k_h = m.harmonic()[0]
    # stress = k_n ext / A_b = kbn ext (both grow by g): breaks at ext = 1e5 / 1e11 = 1 um
    ext_break = 1e5 / scene.micp.kbn
    with Engine(Profile(), cwd=tmp_path) as eng:
        eng.batch(["include in.two"] if (tmp_path / "in.two").write_text(TWO) else [])
        step, broken_at, forces = 0, None, []
        for _ in range(30):  # pull grain 2 at 10 mm/s: 0.1 um per 100-step chunk
            eng.run(100, setup=step == 0)
            step += 100
            eng.batch([f"write_dump all local {BOND_SNAPSHOT} c_lgc_pl[1] c_lgc_pl[2] c_lgc_pl[3] "
                       "c_lgc_bl[1] c_lgc_bl[2]"])
            frame, _ = dumps.read_last_frame(tmp_path / BOND_SNAPSHOT)
            dist = float(frame.table["c_lgc_bl[1]"].iloc[0])
            fn, fs = m.bond_forces(chunkdata.read(tmp_path, m.data_request(), m.shear_keywords, step))
            forces.append((dist, fn[0]))
            new = m.apply_breakage(fn, fs, step)
            if new.any():
                broken_at = dist - 1e-3
                eng.batch(translate(m._start_release(new, m.harmonic(), step)).commands)  # K = 0, out of the topology
                break
        dist, f = np.array(forces).T
        assert np.allclose(f, 2 * k_h * (dist - 1e-3), rtol=1e-3, atol=1e-9)  # tension, 2K(r - r0)
        assert f[-2] > 0.5 * 2 * k_h * ext_break  # the bond really held the grains in tension
        assert broken_at == pytest.approx(ext_break, abs=0.15e-6)
        assert m.break_mode[0] == kin.BOND_TENSILE
        # push grain 2 back through contact into a 2 um overlap: the bond never acts again
        eng.batch(["velocity b set -0.01 0 0"])
        overlaps = []
        for k in range(35):
            eng.run(100, setup=k == 0)  # a full run after delete_bonds
            step += 100
            eng.batch([f"write_dump all local {BOND_SNAPSHOT} c_lgc_pl[1] c_lgc_pl[2] c_lgc_pl[3] "
                       "c_lgc_bl[1] c_lgc_bl[2]", "write_dump all local contacts.dump c_pgl[1] c_pgl[2] c_pgl[3] "
                       "c_pgl[4] c_pgl[5] c_pgl[6] c_pgl[7]"])
            frame, _ = dumps.read_last_frame(tmp_path / BOND_SNAPSHOT)
            assert len(frame.table) == 0  # the engine has no bond left
            fn, fs = m.bond_forces(chunkdata.read(tmp_path, DataRequest(contacts=None, bonds=True), None, step))
            assert fn[0] == 0.0
            assert not m.apply_breakage(fn, fs, step).any() and not m.intact[0]
            frame, _ = dumps.read_last_frame(tmp_path / "contacts.dump")
            c = dumps.name_local_columns(frame, "id force_normal delta", "pgl").table
            overlaps.append(float(c["delta"].max()) if len(c) else 0.0)
        assert max(overlaps) > 1e-6  # the grains touch again and push through their contact only


def test_treated_cell_is_stronger_than_untreated(treated, untreated):
    t = macro.read_macro_csv(treated[2] / "macro.csv")
    u = macro.read_macro_csv(untreated[2] / "macro.csv")
    assert t["bonds_intact"].min() > 50 and (u["bonds_intact"] == 0).all()
    assert t["q_Pa"].max() > 1.5 * u["q_Pa"].max()
    with h5py.File(treated[2] / "results.h5", "r") as f:
        ch = f["chemistry"]
        assert ch.attrs["n_bonds_created"] == f["chemistry/bonds/id1"].shape[0] > 50
        assert ch.attrs["timestep_factor"] > 1
        assert f["chunks/timestep_s"][0] == pytest.approx(ch.attrs["timestep_bonded_s"])
        assert set(f["chemistry/bonds"]) >= {"id1", "id2", "k_n_N_m", "radius_m", "intact", "break_mode",
                                             "break_time_mech_s"}
    for run in (treated, untreated):
        assert run[1].shear["finished"] == 1
        assert t["eps_axial"].iloc[-1] == pytest.approx(0.006, rel=0.05)


def test_zero_urease_rate_gives_the_untreated_mechanical_response(untreated, tmp_path_factory, stage1_store):
    _, _, out, _ = untreated
    with h5py.File(out / "results.h5", "r") as f:
        assert f["chemistry"].attrs["n_bonds_created"] == 0
        assert "no calcite" in f["chemistry"].attrs["bonds_note"]
    none = _run(tmp_path_factory, "none", [], store=stage1_store)  # from the untreated run's stored stage 1
    u = macro.read_macro_csv(out / "macro.csv")
    n = macro.read_macro_csv(none[2] / "macro.csv")
    # same consolidation; the restart only loses tangential histories: peak q within 15 %
    assert u["q_Pa"].max() == pytest.approx(n["q_Pa"].max(), rel=0.15)
    assert u["eps_axial"].iloc[-1] == pytest.approx(n["eps_axial"].iloc[-1], rel=0.05)


def test_no_contacts_at_treatment_start_creates_no_bonds_and_says_so(tmp_path_factory):
    extra = MICP + ["consolidation.max_steps=1", "consolidation.check_every=1", "micp.gap_tolerance=0",
                    "shear.axial_strain_end=0.001"]
    with pytest.warns(NoBondsWarning, match="no pair of grains"):
        _, summary, out, _ = _run(tmp_path_factory, "nocontact", extra)
    with h5py.File(out / "results.h5", "r") as f:
        assert f["chemistry"].attrs["n_bonds_created"] == 0
        assert "gap_tolerance" in f["chemistry"].attrs["bonds_note"]
    assert (macro.read_macro_csv(out / "macro.csv")["bonds_intact"] == 0).all()


def test_saturated_treatment_holds_sigma3_with_the_shrunken_time_step(tmp_path_factory, untreated, stage1_store):
    # t_treat >> tau_m at a fast ureolysis: C = C(tau_m) ~ full pore filling (lam C ~ 60),
    # growth ~3780, dt ~28x below the contact step. With the default lateral servo gains kept at
    # the contact step's physical values (cement.bonded_lateral_servo) the run finishes and
    # sigma3 is held (measured: worst 5.4 %, rms 1.5 %; the earlier per-step re-derivation lost a
    # wall at these gains and spiked sigma3 ~44x at 1/10 of them).
    extra = MICP + ["micp.u_m=1.0", "micp.t_treat=1e8", "shear.axial_strain_end=0.0015"]
    scene, summary, out, wall = _run(tmp_path_factory, "saturated", extra, store=stage1_store)
    chem = CementChemistry(scene)
    c_tau = kin.calcite_content(scene.micp.tau_m, chem.kin)
    with h5py.File(out / "results.h5", "r") as f:
        ch = dict(f["chemistry"].attrs)
        dts = f["chunks/timestep_s"][()]
    assert ch["c_treat_kg_m3"] == pytest.approx(c_tau) and c_tau == pytest.approx(kin.saturation_content(chem.kin),
                                                                                  rel=1e-4)
    assert ch["spring_growth"] == pytest.approx(3784, rel=0.01)
    assert 15 < ch["timestep_factor"] < 62
    assert np.allclose(dts, chem.derived.timestep / ch["timestep_factor"])
    d = chem.derived
    assert ch["lateral_kp"] * ch["lateral_vel_max_m_s"] == pytest.approx(d.lateral_kp * d.lateral_vel_max)
    assert ch["lateral_ki"] * ch["lateral_vel_max_m_s"] == pytest.approx(d.lateral_ki * d.lateral_vel_max)
    table = macro.read_macro_csv(out / "macro.csv")
    assert summary.shear["finished"] == 1
    assert np.isfinite(table.to_numpy()).all()
    assert table["eps_axial"].iloc[-1] == pytest.approx(0.0015, rel=0.05)
    u = macro.read_macro_csv(untreated[2] / "macro.csv")  # the same cell without calcite, to the same strain
    q_untreated = u["q_Pa"][u["eps_axial"] <= table["eps_axial"].iloc[-1]].max()
    print("saturated / untreated peak q", table["q_Pa"].max() / q_untreated)
    assert table["q_Pa"].max() > 3 * q_untreated  # a very stiff bonded block
    assert table["bonds_intact"].iloc[-1] > 50
    dev = (table["sigma3_Pa"] / scene.shear.confining_stress - 1.0).abs()
    assert dev.max() < 0.10 and np.sqrt((dev**2).mean()) < 0.03
