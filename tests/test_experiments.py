"""The paper's dissolution set on a tiny cell: runs, skips finished runs, draws and tabulates."""

import io
from pathlib import Path

import numpy as np
import pytest

from conftest import needs_liggghts
from liggchem import experiments
from liggchem.errors import InputError, OutputError, SceneError
from liggchem.experiments import SETS, STAGE1_CACHE, markdown, run_set
from liggchem.pipeline.stage1 import group as stage1_group
from liggchem.scene import load

TINY = ["cell.n_grains=80", "shear.axial_strain_end=0.004", "shear.chunk_steps=500",
        "numerics.n_classes=4", "output.plots=false", "consolidation.check_every=1000", "consolidation.rest_ratio=1e-3"]


def run_outputs(root: Path) -> dict[str, int]:
    """Each run's results.h5 with its modification time (ns): a re-run would change it."""
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in sorted(root.rglob("results.h5"))}


def test_unknown_set_and_bad_jobs_refused(tmp_path):
    with pytest.raises(InputError, match="set"):
        run_set("nope", tmp_path)
    with pytest.raises(InputError, match="--jobs"):
        run_set("dissolution", tmp_path / "jobs", jobs=0)
    with pytest.raises(InputError, match="--test.*biaxial.*triaxial_3d"):
        run_set("dissolution", tmp_path / "test", test="oedometer")
    with pytest.raises(SceneError, match="micp.kbn"):  # a 3D bond input beside a 2D value it would ignore
        run_set("micp", tmp_path / "micp3d", test="triaxial_3d", overrides=["micp.kbn_3d=2e12", "micp.kbn=2e11"])
    assert list(tmp_path.iterdir()) == []  # nothing written before a refusal


class Planned(Exception):
    pass


@pytest.mark.parametrize("name", ["dissolution", "micp", "creep", "cyclic"])
def test_every_case_gets_the_stage1_cache_grouped_by_its_stage1_input(tmp_path, monkeypatch, name):
    tiny = {"dissolution": TINY, "micp": TINY_MICP, "creep": ["cell.n_grains=60"], "cyclic": TINY_MICP}[name]
    """No engine: the planned tasks, captured before anything runs."""
    seen = {}

    def capture(tasks, groups, jobs, log):
        seen.update(tasks=tasks, groups=groups)
        raise Planned

    monkeypatch.setattr(experiments, "run_in_waves", capture)
    with pytest.raises(Planned):
        run_set(name, tmp_path, seeds=[1, 2], overrides=tiny)
    tasks, groups = seen["tasks"], seen["groups"]
    assert len(tasks) == 2 * len(SETS[name])
    assert all(t.args == ("--stage1-cache", str(tmp_path.absolute() / STAGE1_CACHE)) for t in tasks)
    for task, group in zip(tasks, groups):
        assert group == stage1_group(load(task.scene, list(task.overrides)))
    # per seed, one stage-1 input for the dissolution set (TINY makes numerics.n_classes equal);
    # two for micp and cyclic (loose and dense consolidate with friction 0.5 or 0.23, and 0)
    per_seed = {g for t, g in zip(tasks, groups) if "cell.seed=1" in t.overrides}
    assert len(per_seed) == {"dissolution": 1, "micp": 2, "creep": 1, "cyclic": 2}[name]
    assert len(set(groups)) == 2 * len(per_seed)  # seeds never share


def test_the_cyclic_set_is_treated_and_untreated_dense_and_loose_at_three_ratios():
    cases = SETS["cyclic"]
    scenes = {c.label: load(c.scene, list(c.overrides)) for c in cases}
    assert len(cases) == 12 and len({c.slug for c in cases}) == 12 and len({c.curve for c in cases}) == 4
    for c in cases:
        sc = scenes[c.label]
        assert sc.cell.test == "cyclic" and sc.test_params.max_cycles == experiments.CYCLIC_MAX_CYCLES
        assert sc.consolidation.friction == (0.23 if "loose" in c.curve else 0.0)
        assert (sc.micp.u_m > 0) == ("treated 3.5 d" in c.curve)
    for curve in {c.curve for c in cases}:
        assert sorted(scenes[c.label].test_params.csr for c in cases if c.curve == curve) == list(experiments.CYCLIC_CSRS)
    with pytest.raises(InputError, match="--test.*cyclic.*cyclic_3d"):
        run_set("cyclic", Path("never-written"), test="triaxial_3d")


def test_a_given_stage1_store_is_every_runs_and_a_file_in_its_place_is_refused(tmp_path, monkeypatch):
    seen = {}

    def capture(tasks, groups, jobs, log):
        seen.update(tasks=tasks)
        raise Planned

    monkeypatch.setattr(experiments, "run_in_waves", capture)
    with pytest.raises(Planned):
        run_set("micp", tmp_path / "out", overrides=TINY_MICP, stage1_cache=tmp_path / "shared")
    assert {t.args for t in seen["tasks"]} == {("--stage1-cache", str((tmp_path / "shared").absolute()))}
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match=r"--stage1-cache = .*file.*: expected a directory"):
        run_set("micp", tmp_path / "out2", overrides=TINY_MICP, stage1_cache=tmp_path / "file")
    assert not (tmp_path / "out2").exists()  # refused before anything is written


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_dissolution_set_runs_and_reports(tmp_path, stage1_store):
    table = run_set("dissolution", tmp_path, jobs=2, overrides=TINY, log=io.StringIO(), stage1_cache=stage1_store)
    assert list(table["case"]) == [c.label for c in SETS["dissolution"]]
    by = table.set_index("scene")
    assert by.loc["paper_biaxial", "final_mean_phi"] == 0
    assert by.loc["dissolution_quartz_stress", "final_mean_phi"] < 1e-6
    assert by.loc["dissolution_calcite_stress", "final_mean_phi"] > 0.05
    assert by.loc["dissolution_calcite_stress", "acceleration"] > 0
    for name in ("fig3_q_axial.png", "fig4_volumetric_axial.png", "fig5_phi_time.png",
                 "summary.md", "summary.csv"):
        assert (tmp_path / name).stat().st_size > 0
    assert "calcite, stress law" in (tmp_path / "summary.md").read_text()
    # a second call finds every run finished and only redraws
    before = run_outputs(tmp_path)
    assert len(before) >= len(table)
    again = run_set("dissolution", tmp_path, jobs=2, overrides=TINY, log=io.StringIO(), stage1_cache=stage1_store)
    assert run_outputs(tmp_path) == before  # nothing re-ran: every results.h5 untouched
    assert again.equals(table)
    assert markdown(table).count("\n") == len(table) + 2


TINY_MICP = ["cell.n_grains=100", "cell.void_ratio=0.3", "shear.axial_strain_end=0.004", "shear.chunk_steps=500", "output.plots=false",
             "consolidation.check_every=1000", "consolidation.rest_ratio=1e-3", "micp.settle_steps=500"]
"""The MICP set on a small cell from a denser generated specimen. Its stage 1 at 100 kPa, measured: 24,000 steps
dense and 18,000 loose (porosity 0.206 and 0.225) on 100 grains, against 21,000 and 72,000 on 80 grains (the
frictional loose packing's settling is erratic at these sizes) and 56,000 and 68,000 at the default e = 0.54."""


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_micp_set_runs_and_reports(tmp_path, stage1_store):
    table = run_set("micp", tmp_path, jobs=2, overrides=TINY_MICP, log=io.StringIO(), stage1_cache=stage1_store)
    assert list(table["case"]) == [c.label for c in SETS["micp"]]
    assert len(set(table["run"])) == len(table)  # cases sharing a scene get their own directories
    by = table.set_index("run")
    for run in ("micp_untreated_loose", "micp_untreated_dense"):
        assert by.loc[run, "bonds_created"] == 0 and by.loc[run, "t_treat_d"] == 0
        assert by.loc[run, "timestep_factor"] == pytest.approx(1.0)
    growth = [by.loc[r, "growth"] for r in ("micp_treated_dense-1d", "micp_treated_dense", "micp_treated_dense-7d")]
    assert 1 < growth[0] < growth[1] < growth[2]
    # the laboratory's measures: calcite by dry mass grows with treatment time, and the peak ratio is
    # against the untreated run of the same packing (1 for the untreated runs themselves)
    mass = [by.loc[r, "calcite_mass_pct"] for r in ("micp_treated_dense-1d", "micp_treated_dense",
                                                     "micp_treated_dense-7d")]
    assert 0 < mass[0] < mass[1] < mass[2] < 5
    assert by.loc[["micp_untreated_loose", "micp_untreated_dense"], "peak_ratio"].tolist() == [1.0, 1.0]
    assert by.loc["micp_treated_dense", "peak_ratio"] == pytest.approx(
        by.loc["micp_treated_dense", "peak_q_kPa"] / by.loc["micp_untreated_dense", "peak_q_kPa"])
    assert by.loc["micp_treated_loose", "peak_ratio"] == pytest.approx(
        by.loc["micp_treated_loose", "peak_q_kPa"] / by.loc["micp_untreated_loose", "peak_q_kPa"])
    assert by.loc["micp_treated_dense-7d", "timestep_s"] < by.loc["micp_untreated_dense", "timestep_s"]
    assert (by.loc[[r for r in by.index if "treated_" in r and "untreated" not in r], "bonds_created"] > 0).all()
    assert (table["bonds_broken"] == table["broken_tensile"] + table["broken_shear"]).all()
    assert table["porosity_consolidated"].between(0.05, 0.4).all()
    for name in ("fig6_7_q_axial.png", "fig6_7_volumetric_axial.png", "bonds_axial.png", "summary.md",
                 "summary.csv"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "summary.md").read_text()
    assert "dense, treated 7 d" in md and "bonds_broken" in md and "timestep_s" in md
    before = run_outputs(tmp_path)
    assert len(before) >= len(table)
    again = run_set("micp", tmp_path, jobs=2, overrides=TINY_MICP, log=io.StringIO(), stage1_cache=stage1_store)
    assert run_outputs(tmp_path) == before  # nothing re-ran: every results.h5 untouched
    assert again.equals(table)
    # the same directory asked for another scene: refused naming the fields, before anything runs
    with pytest.raises(OutputError, match=r"another scene \(micp\.cemented_friction is 1\.0 there, 0\.23 asked;"
                                          r" also .*micp\.preset"):
        run_set("micp", tmp_path, jobs=2, overrides=[*TINY_MICP, "micp.preset=calibrated"], log=io.StringIO())
    assert run_outputs(tmp_path) == before


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_cyclic_set_runs_draws_and_tabulates(tmp_path, monkeypatch, stage1_store):
    """Two of the set's cases (the loose cell untreated and treated, CSR 0.1) on the small cell of the
    cyclic engine tests (the same stage-1 input: one stored consolidation): the whole path of
    ``liggchem paper cyclic``, from the runs to the table and the CSR - N_L figure."""
    two = tuple(c for c in SETS["cyclic"] if c.curve.startswith("loose") and "CSR 0.1" in c.label)
    monkeypatch.setitem(SETS, "cyclic", two)
    small = ["cell.n_grains=150", "output.plots=false", "consolidation.check_every=1000",
             "consolidation.rest_ratio=1e-3", "cyclic.inertial_number=1e-4", "cyclic.max_cycles=3"]
    table = run_set("cyclic", tmp_path, jobs=2, overrides=small, log=io.StringIO(), stage1_cache=stage1_store)
    by = table.set_index("curve")
    bare, cemented = by.loc["loose, untreated"], by.loc["loose, treated 3.5 d"]
    assert bare["liquefied"] == 1 and bare["N_L"] <= 2 and bare["calcite_kg_m3"] == 0
    assert cemented["liquefied"] == 0 and cemented["cycles"] == 3 and cemented["calcite_kg_m3"] > 0
    assert cemented["bonds_intact_end"] > 0 and np.isnan(cemented["N_L"])
    assert (table["csr"] == 0.1).all() and (table["worst_area_deviation"] < 1e-6).all()
    for name in ("csr_nl.png", "cyclic_ru.png", "summary.csv", "summary.md"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "summary.md").read_text()
    assert "N_L" in md and "loose, treated 3.5 d, CSR 0.1" in md and md.count("\n") == len(table) + 2


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_strain_controlled_cyclic_set_runs_draws_and_tabulates(tmp_path, monkeypatch, stage1_store):
    """``liggchem paper cyclic_strain`` on one case (the loose untreated cell at the set's largest strain
    amplitude) on the cyclic set test's cell (one stored consolidation for both): the runs are strain
    controlled at the case's amplitude, and the table and the amplitude - N_L figure come out."""
    amp = max(experiments.CYCLIC_STRAINS)
    one = tuple(c for c in SETS["cyclic_strain"] if c.curve == "loose, untreated" and f"amp{amp:g}" in c.slug)
    assert len(one) == 1 and len(SETS["cyclic_strain"]) == len(SETS["cyclic"])
    monkeypatch.setitem(SETS, "cyclic_strain", one)
    small = ["cell.n_grains=150", "output.plots=false", "consolidation.check_every=1000",
             "consolidation.rest_ratio=1e-3", "cyclic.inertial_number=1e-4", "cyclic.max_cycles=3"]
    table = run_set("cyclic_strain", tmp_path, jobs=1, overrides=small, log=io.StringIO(), stage1_cache=stage1_store)
    row = table.iloc[0]
    assert row["strain_amplitude"] == amp and np.isnan(row["csr"])
    # 0.5 % of strain at constant area collapses the loose uncemented cell: r_u 0.96 within the first half cycle
    # (measured; N_L = 0.5)
    assert row["cycles"] >= 1 and row["r_u_final"] > 0.5
    run = lc_run(tmp_path, one[0])
    assert run.summary["control"] == "strain"
    assert run.table["eps_a_max"].max() == pytest.approx(amp, rel=0.02)  # the platens turned at +amp
    for name in ("strain_nl.png", "cyclic_ru.png", "summary.csv", "summary.md"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "summary.md").read_text()
    assert "strain_amplitude" in md and "| csr |" not in md and "turn_overshoot" not in md


def lc_run(out, case):
    from liggchem.rundir import Run

    return Run.open(experiments.case_dir(out, case, None))
