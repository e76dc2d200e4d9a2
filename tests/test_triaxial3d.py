"""The 3D triaxial cell (cell.test = "triaxial_3d"): input checks and the specimen without the engine,
then real LIGGGHTS runs of a 200-grain cuboid: stage 1 on six walls, the four lateral servos holding
sigma3 (and sigma2 in a true triaxial test), eps_v's sign, q from the raw wall forces over the
current wall areas, a hand run of the rendered deck, and a killed run resumed."""

import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

import liggchem as lc
from conftest import HAVE_LIGGGHTS, needs_liggghts
from liggchem import macro
from liggchem.testtypes import triaxial3d
from liggchem.liggghts import deck as dk
from liggchem import checkpoints as ckpt
from liggchem.scene import derive
from liggchem.specimen3d import SizeDistribution, generate
from test_checkpoint import WINDOW, assert_contiguous, cli_args, curve_deviation, kill_after_checkpoint

SLOW_FIXTURES = ("cells",)
"""Module fixtures that run the engine for longer than a few seconds: their tests are slow (conftest.py)."""

SMALL = ["cell.n_grains=200", "cell.void_ratio=0.9", "consolidation.rest_ratio=1e-3", "shear.chunk_steps=400", "output.sample_every=100", "output.sample_strain=0",
         "output.min_samples=0", "consolidation.check_every=1000", "output.checkpoint_every=0"]
LATERAL = ["s_left", "s_right", "s_front", "s_back"]


def exact_strain(overrides: list[str], steps: int = 2000) -> float:
    """An axial strain whose shear stage is exactly ``steps`` steps (a multiple of the sample
    interval, so the last sample is the last step)."""
    d = derive(lc.Scene.load("triaxial_3d", set=overrides))
    return (steps - 0.5) * d.strain_rate * d.timestep


# -- no engine --------------------------------------------------------------------------------------


BAD = [
    (["cell.test=\"triaxial\""], "cell.test",
     "'biaxial', 'cyclic', 'cyclic_3d', 'oedometer', 'oedometer_3d', 'probe', 'probe_3d' or 'triaxial_3d'"),
    (["cell.sieve=[[0.8e-3,0],[0.9e-3,60],[1.0e-3,50],[1.1e-3,100]]"], "cell.sieve", "not monotonic"),
    (["cell.sieve=[[0.8e-3,10],[1.1e-3,100]]"], "cell.sieve", "from 0 at the first row"),
    (["cell.n_grains=20"], "cell.n_grains", "at least 3 grains wide"),
    (["cell.void_ratio=0.6"], "cell.void_ratio", ">= 0.8"),
    (["chemistry.model=\"micp\"", "micp.chemical_duration=0", "micp.kbn_3d=2e12", "micp.kbn=2e11"], "micp.kbn",
     "micp.kbn_3d set"),
    (["cell.test=\"biaxial\"", "cell.void_ratio=0.54"], "contact.kn_3d",
     "the 3D cuboid, 'cyclic_3d', 'oedometer_3d', 'probe_3d' or 'triaxial_3d'"),
    (["shear.intermediate_stress=-1"], "shear.intermediate_stress", "> 0"),
]


@pytest.mark.parametrize("overrides,field,allowed", BAD)
def test_bad_input_is_one_line_naming_the_field_before_anything_is_written(tmp_path, overrides, field, allowed):
    out = tmp_path / "run"
    proc = subprocess.run(cli_args(out, overrides, "triaxial_3d"), capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert f"'{field}'" in lines[0] and allowed in lines[0], lines[0]
    assert not out.exists()


def test_sieve_csv_is_read_relative_to_the_scene_and_refused_when_malformed(tmp_path):
    (tmp_path / "curves").mkdir()
    (tmp_path / "curves" / "sand.csv").write_text("diameter_mm,percent_passing\n0.6,0\n0.8,30\n1.0,80\n1.2,100\n")
    (tmp_path / "s.toml").write_text('[cell]\ntest = "triaxial_3d"\nvoid_ratio = 0.85\nsieve_csv = "curves/sand.csv"\n'
                                     "[contact]\nkn_3d = 4e5\nks_3d = 4e5\n")
    scene = lc.Scene.load(tmp_path / "s.toml")
    assert (scene.cell.d_min, scene.cell.d_max) == (0.6e-3, 1.2e-3)
    assert lc.Scene.load(lc.Scene.load(scene.to_dict()).to_dict()) == scene  # the curve travels with the scene
    check = subprocess.run([sys.executable, "-m", "liggchem", "check", str(tmp_path / "s.toml")], cwd="/",
                           capture_output=True, text=True, timeout=60)  # the command line reads it from elsewhere
    assert check.returncode == 0, check.stderr
    for text, allowed in (("size,percent\n0.6,0\n1.2,100\n", "header"),
                          ("diameter_mm,percent_passing\n0.6,0\n0.8,50\n1.0,40\n1.2,100\n", "not monotonic"),
                          ("diameter_mm,percent_passing\n0.6,0\n0.5,50\n1.2,100\n", "not increasing")):
        (tmp_path / "curves" / "sand.csv").write_text(text)
        with pytest.raises(lc.SceneError, match="cell.sieve") as err:
            lc.Scene.load(tmp_path / "s.toml")
        assert allowed in str(err.value)
    with pytest.raises(lc.SceneError, match="cell.sieve_csv.*cannot read"):
        lc.Scene.load(tmp_path / "s.toml", set=['cell.sieve_csv="/nonexistent.csv"'])


@pytest.mark.slow
def test_sieve_specimen_follows_the_curve_by_mass():
    rows = [[0.6e-3, 0.0], [0.8e-3, 30.0], [1.0e-3, 80.0], [1.2e-3, 100.0]]
    dist = SizeDistribution.from_sieve(rows)
    spec = generate(4000, dist, 0.85, 2.0, seed=11)
    passing = dist.percent_passing(spec.diameters, [r[0] for r in rows])
    assert np.allclose(passing, [r[1] for r in rows], atol=2.0), passing
    assert spec.diameters.min() >= 0.6e-3 and spec.diameters.max() <= 1.2e-3


def test_specimen_is_overlap_free_inside_the_cuboid_at_the_target_void_ratio():
    spec = generate(400, SizeDistribution.uniform(0.75e-3, 1.1e-3), 0.85, 2.0, seed=7)
    assert spec.min_gap() > 0
    assert spec.void_ratio == pytest.approx(0.85, rel=1e-12)
    assert spec.width == spec.depth and spec.height == pytest.approx(2 * spec.width)
    again = generate(400, SizeDistribution.uniform(0.75e-3, 1.1e-3), 0.85, 2.0, seed=7)
    assert np.array_equal(again.positions, spec.positions)


# -- engine -----------------------------------------------------------------------------------------

RAW = ("f_top[3]", "f_bottom[3]", "f_left[1]", "f_right[1]", "f_front[2]", "f_back[2]",
       "f_left[7]", "f_right[7]", "f_front[8]", "f_back[8]", "f_bottom[9]", "f_top[9]")


@pytest.fixture(scope="module")
def cells(tmp_path_factory):
    """A co-driven run, a hand run of the same rendered deck (its last line prints the walls' raw
    force and position vectors), a true triaxial run (sigma2 = 1.5 sigma3), and a run killed after
    its second checkpoint and resumed beside its uninterrupted twin."""
    if not HAVE_LIGGGHTS:
        pytest.skip("LIGGGHTS binary 'liggghts' not on PATH")
    base = tmp_path_factory.mktemp("tri3d")
    over = SMALL + [f"shear.axial_strain_end={exact_strain(SMALL):.17g}"]
    scene = lc.Scene.load("triaxial_3d", set=over)
    hand = base / "hand"
    lc.render(scene, hand)
    main = hand / dk.MAIN
    names = [f"lgc_raw{k}" for k in range(len(RAW))]
    main.write_text(main.read_text() + "".join(f"variable {n} equal {r}\n" for n, r in zip(names, RAW))
                    + 'print "RAW' + "".join(f" ${{{n}}}" for n in names) + '"\n')
    ck = SMALL + ["shear.axial_strain_end=0.008", "output.checkpoint_every=2"]
    true3 = over + ["shear.intermediate_stress=1.5e6"]
    # the co-driven run and the hand run consolidate in their own engines (they are compared to 1e-6);
    # the others share one stored consolidation (stored by "ref", which the resumed run is compared with)
    store = ("triaxial_3d", "--stage1-cache", str(base / "stage1"))
    with ThreadPoolExecutor(2) as pool:
        co = pool.submit(subprocess.run, cli_args(base / "co", over, "triaxial_3d"), capture_output=True,
                         text=True, timeout=600)
        ref = pool.submit(subprocess.run, cli_args(base / "ref", ck, *store), capture_output=True,
                          text=True, timeout=600)
        for proc in (co.result(), ref.result()):
            assert proc.returncode == 0, proc.stderr[-2000:]
        hp = pool.submit(subprocess.run, ["liggghts", "-in", dk.MAIN, "-log", "none"], cwd=hand,
                         capture_output=True, text=True, timeout=600)
        tp = pool.submit(subprocess.run, cli_args(base / "true", true3, *store), capture_output=True,
                         text=True, timeout=600)
        manifest = kill_after_checkpoint(base / "cut", ck, index=2, timeout=600, scene=store[0], extra=store[1:])
        for proc in (hp.result(), tp.result()):
            assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
        raw_line = [line for line in hp.result().stdout.splitlines() if line.startswith("RAW ")][-1]
    shutil.copytree(base / "cut", base / "killed")
    shutil.copytree(base / "cut", base / "two")  # the same checkpoint, resumed on two MPI ranks
    with ThreadPoolExecutor(2) as pool:
        runs = [pool.submit(subprocess.run, [sys.executable, "-m", "liggchem", "run", "--quiet", "--resume",
                                             str(base / name), *extra], capture_output=True, text=True, timeout=900)
                for name, extra in (("cut", []), ("two", ["--np", "2"]))]
        for r in runs:
            assert r.result().returncode == 0, r.result().stderr[-3000:]
    raw = dict(zip(RAW, (float(v) for v in raw_line.split()[1:])))
    return {"base": base, "scene": scene, "raw": raw, "manifest": manifest}


def samples(run_dir: Path, name: str) -> pd.DataFrame:
    rows, _ = macro.read_samples(run_dir / name, columns=list(triaxial3d.TEST.cell.layout.sample_fields))
    return pd.DataFrame(rows, columns=list(triaxial3d.TEST.cell.layout.sample_fields))


@needs_liggghts
@pytest.mark.engine
def test_stage1_brings_all_six_walls_to_sigma0_and_rest(cells):
    stage1 = lc.Run.open(cells["base"] / "co").consolidation
    last = stage1.iloc[-1]
    walls = triaxial3d.TEST.cell.layout.wall_stress_columns
    assert len(walls) == 6
    tol = cells["scene"].consolidation.tolerance
    assert all(abs(last[c] / 1e6 - 1) < tol for c in walls), last[walls]
    assert last["porosity"] < stage1["porosity"].iloc[0]  # the cuboid compacted


@needs_liggghts
@pytest.mark.engine
@pytest.mark.parametrize("run,targets", [("co", (1e6, 1e6)), ("true", (1e6, 1.5e6))])
def test_servo_holds_sigma3_and_sigma2_on_each_of_the_four_lateral_walls(cells, run, targets):
    s = samples(cells["base"] / run, dk.SHEAR_SAMPLES)
    h0 = s["H"].iloc[0]
    shearing = s[(h0 - s["H"]) / h0 > 1e-3]  # past the platens' start from rest
    assert len(shearing) > 10
    worst = {w: float(np.max(np.abs(shearing[w] / (targets[0] if w in ("s_left", "s_right") else targets[1]) - 1)))
             for w in LATERAL}
    print(f"\n{run}: worst lateral deviation per wall (%): {({w: round(100 * v, 3) for w, v in worst.items()})}")
    assert max(worst.values()) < 0.02
    table = lc.Run.open(cells["base"] / run).macro
    assert list(table.columns[:len(triaxial3d.TEST.cell.layout.macro_columns)]) == list(
        triaxial3d.TEST.cell.layout.macro_columns)  # the cuboid's mechanics columns, then the model's
    assert "sigma2_Pa" in triaxial3d.TEST.cell.layout.macro_columns
    assert np.allclose(table["sigma2_Pa"].iloc[5:], targets[1], rtol=0.02)
    assert np.allclose(table["sigma3_Pa"].iloc[5:], targets[0], rtol=0.02)
    assert (table["q_Pa"].iloc[-1] > 0.3e6)  # the platens load the sample
    with h5py.File(cells["base"] / run / "results.h5", "r") as f:  # the monitor judges each wall pair by its target
        assert f["coupling"].attrs["sigma3_samples_out_of_band"] == 0  # sigma2 = 1.5 sigma3 is no excursion


@needs_liggghts
@pytest.mark.engine
def test_eps_v_is_compaction_positive_and_below_eps_a_in_the_elastic_start(cells):
    table = lc.Run.open(cells["base"] / "co").macro
    early = table[(table["eps_axial"] > 0) & (table["eps_axial"] < 2e-3)]
    assert len(early) > 3
    # loading at constant lateral stress first compacts the packing, by less than the axial strain
    # (a lateral strain opposite to the axial one): 0 < eps_v <= eps_a
    assert (early["eps_vol"] > 0).all() and (early["eps_vol"] <= early["eps_axial"] * (1 + 1e-9)).all()
    # compaction positive: where eps_v grows, porosity falls
    assert np.all(np.sign(np.diff(table["eps_vol"])) == -np.sign(np.diff(table["porosity"])))


@needs_liggghts
@pytest.mark.engine
def test_q_is_platen_minus_lateral_stress_from_raw_wall_forces_over_current_areas(cells):
    r = cells["raw"]
    w, d, h = r["f_right[7]"] - r["f_left[7]"], r["f_back[8]"] - r["f_front[8]"], r["f_top[9]"] - r["f_bottom[9]"]
    pushed = [r["f_top[3]"], -r["f_bottom[3]"], r["f_right[1]"], -r["f_left[1]"], r["f_back[2]"], -r["f_front[2]"]]
    assert min(pushed) > 0  # every wall is pushed outwards: compression is positive
    sigma1 = 0.5 * (r["f_top[3]"] - r["f_bottom[3]"]) / (w * d)
    sigma3 = 0.5 * (r["f_right[1]"] - r["f_left[1]"]) / (d * h)
    sigma2 = 0.5 * (r["f_back[2]"] - r["f_front[2]"]) / (w * h)
    last = lc.Run.open(cells["base"] / "hand").macro.iloc[-1]
    assert last["sigma1_Pa"] == pytest.approx(sigma1, rel=1e-9)
    assert last["sigma3_Pa"] == pytest.approx(sigma3, rel=1e-9)
    assert last["sigma2_Pa"] == pytest.approx(sigma2, rel=1e-9)
    assert last["q_Pa"] == pytest.approx(sigma1 - sigma3, rel=1e-9)


@needs_liggghts
@pytest.mark.engine
def test_hand_run_of_the_rendered_deck_reproduces_the_codriven_curve(cells):
    hand = lc.Run.open(cells["base"] / "hand").macro
    co = macro.read_macro_csv(cells["base"] / "co" / "macro.csv")
    assert list(hand["step"]) == list(co["step"])
    dq, dv = curve_deviation(co, hand)
    print(f"\nhand vs co-driven: max|dq|/max q = {dq:.3g}, max|d eps_v|/eps_a = {dv:.3g}")
    assert dq <= 1e-6 and dv <= 1e-6
    assert lc.Run.open(cells["base"] / "co").summary["peak_source"] == "engine"
    assert sorted(p.name for p in (cells["base"] / "co" / "plots").glob("*.png"))


@needs_liggghts
@pytest.mark.engine
def test_killed_3d_run_resumes_to_the_uninterrupted_curve(cells):
    base, manifest = cells["base"], cells["manifest"]
    ref = assert_contiguous(base / "ref", 100)
    res = assert_contiguous(base / "cut", 100)
    assert list(res["step"]) == list(ref["step"])
    before = ref["step"].to_numpy() <= manifest["step"]
    assert before.any() and (~before).any()
    assert res[before].equals(ref[before]), "rows before the checkpoint changed"
    eps_ck = ref["eps_axial"][before].iloc[-1]
    window = (~before) & (ref["eps_axial"].to_numpy() <= eps_ck + WINDOW)
    dq, dv = curve_deviation(ref, res, window)
    s2 = float(np.max(np.abs(res["sigma2_Pa"][window] - ref["sigma2_Pa"][window]))) / 1e6
    print(f"\n3D resume at step {manifest['step']}: max|dq|/max q = {100 * dq:.3f} %, max|d eps_v|/eps_a = "
          f"{100 * dv:.3f} %, max|d sigma2|/sigma2 = {100 * s2:.3f} % within {WINDOW} strain")
    assert dq < 0.01 and dv < 0.01 and s2 < 0.01
    with h5py.File(base / "cut" / "results.h5", "r") as f:
        assert list(f.attrs["resumed_from_steps"]) == [manifest["step"]]
        assert len(f["checkpoints"].attrs["servo_seed_bias"]) == 4  # all four lateral walls re-seeded
    resume_deck = (base / "cut" / "in.resume").read_text()
    assert resume_deck.count("read_restart") == 1 and "variable        D0 equal" in resume_deck
    assert (base / "cut" / ckpt.MANIFEST).exists()


@needs_liggghts
@pytest.mark.engine
def test_two_ranks_continue_the_3d_checkpoint_as_one_does(cells):
    base, manifest = cells["base"], cells["manifest"]
    one = assert_contiguous(base / "cut", 100)
    two = assert_contiguous(base / "two", 100)
    before = one["step"].to_numpy() <= manifest["step"]
    assert two[before].equals(one[before])
    window = (~before) & (one["eps_axial"].to_numpy() <= one["eps_axial"][before].iloc[-1] + WINDOW)
    dq, dv = curve_deviation(one, two, window)
    print(f"\n3D, 2 ranks vs 1 from the same checkpoint: max|dq|/max q = {100 * dq:.3f} %, "
          f"max|d eps_v|/eps_a = {100 * dv:.3f} % within {WINDOW} strain")
    assert dq < 0.01 and dv < 0.01
