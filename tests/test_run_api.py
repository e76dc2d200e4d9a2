"""lc.Run, the one reader of a run directory: a finished tiny run, the same run with its
results.h5 gone or cut short, a run killed while it shears, a deck run by hand, a synthetic
results.h5 (ragged and 2-D tables, no engine), plots that leave matplotlib's state alone."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import liggchem as lc
from conftest import needs_liggghts
from liggchem import macro, testtypes
from liggchem.testtypes import biaxial
from liggchem.errors import OutputError
from liggchem.results import Results
from liggchem.rundir import Run, frame

SLOW_FIXTURES = ("tiny",)
"""Module fixtures that run the engine for longer than a few seconds: their tests are slow (conftest.py)."""

TINY = {"cell.n_grains": 120, "shear.axial_strain_end": 0.006, "shear.chunk_steps": 500,
        "output.sample_every": 100, "output.plots": False, "output.checkpoint_every": 1,
        "consolidation.check_every": 1000, "consolidation.rest_ratio": 1e-3}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One finished co-driven run (120 grains, 0.6 % axial strain, a checkpoint every chunk)."""
    out = tmp_path_factory.mktemp("run") / "tiny"
    run = lc.run(lc.Scene.load("default", set=TINY), out)
    return run


# -- no engine ----------------------------------------------------------------------------------


def test_lc_run_stays_the_function_after_every_submodule_is_imported():
    """No submodule shadows a function of the public API (a module named like one would)."""
    import importlib
    import pkgutil

    for m in pkgutil.walk_packages(lc.__path__, "liggchem."):
        if not m.name.endswith("__main__"):
            importlib.import_module(m.name)
    assert callable(lc.run) and callable(lc.resume) and callable(lc.render)
    assert lc.run.__module__ == "liggchem.api" and lc.Run.__module__ == "liggchem.rundir"


def test_not_a_run_directory_is_one_line_output_error(tmp_path):
    with pytest.raises(OutputError, match="does not exist") as missing:
        Run.open(tmp_path / "nope")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(OutputError, match="is not a run directory") as empty:
        Run.open(tmp_path)
    for err in (missing, empty):
        assert "\n" not in str(err.value)
    with pytest.raises(OutputError, match="not a directory"):
        Run.open(tmp_path / "notes.txt")


def test_synthetic_results_ragged_and_two_dimensional_tables(tmp_path):
    """A results.h5 as a killed writer may leave it: one column appended, the other not; a
    2-D grain snapshot table read long with grain ids; attributes as plain Python values."""
    with Results(tmp_path / "results.h5") as r:
        r.set_attrs({"status": "running", "n_grains": 3, "chemistry_model": "toy", "flag": True,
                     "walls": [1.0, 2.0]})
        r.append("macro", {"step": np.array([10, 20]), "q_Pa": np.array([1.0, 2.0]),
                           "eps_axial": np.array([0.001, 0.002])})
        r.append("macro", {"step": np.array([30])})  # cut short: q_Pa and eps_axial never appended
        r.append("chemistry/grains", {"chunk": np.array([1, 2]), "step": np.array([10, 20]),
                                      "xi": np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])})
        r.set_attrs({"rate": 2.5, "law": "toy"}, group="chemistry")
    run = Run.open(tmp_path)
    assert run.status == "running"
    assert run.attrs["n_grains"] == 3 and type(run.attrs["n_grains"]) is int
    assert run.attrs["flag"] == 1 and run.attrs["walls"] == [1.0, 2.0]
    m = run.macro
    assert list(m["step"]) == [10, 20]
    assert list(m.columns[:2]) == ["step", "eps_axial"]  # the CSV's column order, not HDF5's
    assert any("unequal length" in p for p in run.problems)
    assert list(run.chemistry) == ["grains"] and run.chemistry.model == "toy"
    assert run.chemistry.attrs == {"rate": 2.5, "law": "toy"}
    g = run.chemistry["grains"]
    assert list(g.columns) == ["chunk", "step", "id", "xi"]
    assert list(g["id"]) == [1, 2, 3, 1, 2, 3] and list(g["chunk"]) == [1, 1, 1, 2, 2, 2]
    assert g["xi"].tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    with pytest.raises(KeyError, match="grains"):
        run.chemistry["bonds"]
    assert run.chunks.empty and list(run.chunks.columns)[:2] == ["index", "step_start"]
    assert run.summary == {} and run.checkpoint is None


def test_hand_run_file_names_are_the_decks():
    from liggchem.liggghts import deck as deckmod
    from liggchem.rundir import CONSOLIDATION_SAMPLES, DECK_META, SHEAR_SAMPLES

    assert (SHEAR_SAMPLES, CONSOLIDATION_SAMPLES, DECK_META) == (
        deckmod.SHEAR_SAMPLES, deckmod.CONSOLIDATION_SAMPLES, deckmod.META)


# -- a finished run -----------------------------------------------------------------------------

@pytest.mark.engine
@needs_liggghts
def test_finished_run_tables_match_its_files(tiny):
    run = Run.open(tiny.path)
    assert run.status == "finished" and run.problems == []
    csv = macro.read_macro_csv(run.path / "macro.csv")
    m = run.macro
    assert list(m.columns) == list(biaxial.TEST.cell.layout.macro_columns) and run.model_columns == []
    assert len(m) == len(csv) > 5
    assert list(m["step"]) == list(csv["step"])
    assert m["eps_axial"].iloc[0] == pytest.approx(csv["eps_axial"].iloc[0], rel=1e-9)
    assert m["eps_axial"].iloc[-1] == pytest.approx(csv["eps_axial"].iloc[-1], rel=1e-9)
    assert m["eps_axial"].iloc[0] == 0.0 and 0 < m["eps_axial"].iloc[1] < 0.001  # from the start of shear
    assert 0.005 < m["eps_axial"].iloc[-1] <= 0.0062
    cons = pd.read_csv(run.path / "consolidation.csv")
    assert len(run.consolidation) == len(cons) and list(run.consolidation.columns) == list(biaxial.TEST.cell.layout.consolidation_columns)
    assert run.sources == {"macro": "results.h5", "consolidation": "results.h5"}
    chunks = run.chunks
    assert len(chunks) == run.attrs["shear_chunks"] >= 2
    assert list(chunks["index"]) == list(range(len(chunks)))
    assert 0 <= chunks["step_end"].iloc[-1] - m["step"].iloc[-1] < 100  # last sample within the last chunk
    # the peak of every 5th step (the engine's running maximum), never below the sampled curve's
    assert run.summary["peak_source"] == "engine"
    assert m["q_Pa"].max() * (1 - 1e-9) <= run.summary["peak_q_Pa"] < 1.05 * m["q_Pa"].max()
    assert run.summary["finished"] == 1
    assert run.attrs_of("consolidation")["converged"] == 1


@pytest.mark.engine
@needs_liggghts
def test_finished_run_attrs_scene_checkpoint_repr(tiny):
    run = Run.open(tiny.path)
    attrs = run.attrs
    assert attrs["n_grains"] == 120 and attrs["scene_name"] == "default" and attrs["chemistry_model"] == "none"
    assert all(isinstance(v, (str, int, float, list)) for v in attrs.values())
    assert json.dumps(attrs)  # plain Python values
    assert isinstance(run.scene, lc.Scene)
    assert run.scene.cell.n_grains == 120 and run.scene.shear.axial_strain_end == pytest.approx(0.006)
    assert len(run.chemistry) == 0 and run.chemistry.attrs == {}
    ck = run.checkpoint
    assert ck is not None and 1 <= ck.index < attrs["shear_chunks"]
    assert (run.path / ck.restart).is_file()
    text = repr(run)
    assert "'default'" in text and "finished" in text and "120 grains" in text
    assert f"{len(run.macro)} macro rows" in text
    assert run == Run.open(str(run.path)) and Run.open(run) is run


@pytest.mark.engine
@needs_liggghts
def test_run_without_results_h5_reads_the_csv(tiny, tmp_path):
    copy = tmp_path / "no-h5"
    shutil.copytree(tiny.path, copy)
    (copy / "results.h5").unlink()
    run = Run.open(copy)
    csv = macro.read_macro_csv(copy / "macro.csv")
    assert len(run.macro) == len(csv) and run.sources["macro"] == "macro.csv"
    assert np.array_equal(run.macro["q_Pa"].to_numpy(), csv["q_Pa"].to_numpy())
    assert len(run.consolidation) == len(pd.read_csv(copy / "consolidation.csv"))
    assert run.status == "unknown" and run.attrs == {} and run.summary == {}
    assert run.chunks.empty and len(run.chemistry) == 0
    assert any("macro read from macro.csv" in p for p in run.problems)
    assert run.scene.cell.n_grains == 120  # scene.toml is still there


@pytest.mark.engine
@needs_liggghts
def test_corrupt_results_h5_is_reported_not_raised(tiny, tmp_path):
    copy = tmp_path / "cut"
    shutil.copytree(tiny.path, copy)
    data = (copy / "results.h5").read_bytes()
    (copy / "results.h5").write_bytes(data[:2048])  # a copy or a write cut short
    run = Run.open(copy)
    assert len(run.macro) == len(macro.read_macro_csv(copy / "macro.csv"))
    assert run.sources["macro"] == "macro.csv"
    assert run.status == "unknown"
    assert any(p.startswith("results.h5: cannot read") for p in run.problems)
    assert "problem" in repr(run)


@pytest.mark.engine
@needs_liggghts
def test_compare_and_frame_put_runs_side_by_side(tiny, tmp_path):
    copy = tmp_path / "twin"
    shutil.copytree(tiny.path, copy)
    n = len(tiny.macro)
    long = Run.compare({"a": tiny, "b": copy}, columns=["eps_axial", "q_Pa"])
    assert list(long.columns) == ["run", "eps_axial", "q_Pa"] and len(long) == 2 * n
    assert list(long.groupby("run").size()) == [n, n]
    wide = frame([tiny.path, copy], "q_Pa", index="step")
    assert list(wide.columns) == ["tiny", "twin"] and len(wide) == n
    assert np.allclose(wide["tiny"], wide["twin"])


# -- a run killed while shearing ---------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_run_killed_mid_shear_is_readable(tmp_path):
    """SIGKILL to the co-driver and its engine after a few shear chunks: the writer never
    closes results.h5 nor writes its status."""
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "liggchem", "run", "--out", str(out), "--quiet",
           "--set", "cell.n_grains=100", "--set", "shear.axial_strain_end=0.01", "--set", "shear.inertial_number=1e-4",
           "--set", "shear.chunk_steps=300", "--set", "output.plots=false", "--set", "output.checkpoint_every=0",
           "--set", "consolidation.check_every=1000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            path = out / "macro.csv"
            if path.exists() and len(macro.read_macro_csv(path)) >= 6:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    run = Run.open(out)
    csv = macro.read_macro_csv(out / "macro.csv")
    m = run.macro
    assert 3 <= len(m) <= len(csv)  # results.h5 is at most one chunk behind macro.csv
    assert list(m["step"]) == list(csv["step"][: len(m)])
    if run.sources["macro"] == "results.h5":
        assert run.status == "running"  # never got to write 'finished'
        assert run.summary == {}
    else:  # the kill left the file unreadable: said so
        assert any("results.h5" in p for p in run.problems)
    assert m["eps_axial"].iloc[-1] < 0.009


# -- a deck run by hand -------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_hand_run_deck_gives_macro_from_samples_without_writing(tmp_path):
    scene = lc.Scene.load("default", set={"cell.n_grains": 100, "shear.axial_strain_end": 0.004,
                                          "output.sample_every": 100, "consolidation.check_every": 1000,
                                          "consolidation.rest_ratio": 1e-3})  # the subject: the hand run's outputs
    lc.render(scene, tmp_path)
    proc = subprocess.run(["liggghts", "-in", "in.liggchem", "-log", "none"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:]
    rows, _ = macro.read_samples(tmp_path / "shear_samples.txt",
                                 columns=testtypes.of(scene).cell.layout.sample_columns)
    run = Run.open(tmp_path)
    m = run.macro
    assert run.sources["macro"] == "shear_samples.txt" and len(m) == len(rows) + 1 > 3  # + the start of shear
    assert m["eps_axial"].iloc[0] == 0.0 and m["time_mech_s"].iloc[0] == 0.0
    assert m.attrs["peak"]["q"] >= m["q_Pa"].max() * (1 - 1e-9)  # the deck's running peak, appended at its end
    assert not (tmp_path / "macro.csv").exists()  # reading writes nothing
    assert m["eps_axial"].is_monotonic_increasing
    assert 0.0035 < m["eps_axial"].iloc[-1] <= 0.0042
    assert m["time_mech_s"].iloc[1] > 0 and "mean_phi" not in m and run.model_columns == []  # no chemistry
    cons, _ = macro.read_samples(tmp_path / "consolidation_samples.txt",
                                 columns=testtypes.of(scene).cell.layout.sample_columns)
    assert run.sources.get("consolidation") is None  # not read yet
    assert len(run.consolidation) == len(cons) > 0 and run.sources["consolidation"] == "consolidation_samples.txt"
    assert run.status == "unknown" and run.attrs == {} and run.chunks.empty
    # liggchem plot / macro_table still write macro.csv for a hand run
    from liggchem.rundir import plot_run

    written = plot_run(tmp_path)
    assert [p.name for p in written] == ["q_axial.png", "volumetric_axial.png", "report.png", "report.html", "report.txt"]
    again = macro.read_macro_csv(tmp_path / "macro.csv")
    assert len(again) == len(m) and np.allclose(again["q_Pa"], m["q_Pa"], rtol=1e-8)


# -- plots --------------------------------------------------------------------------------------


@pytest.mark.engine
@needs_liggghts
def test_plot_returns_figures_and_leaves_the_backend(tiny, tmp_path):
    import matplotlib
    from matplotlib.figure import Figure

    before = matplotlib.get_backend()
    import liggchem.plots  # noqa: F401

    figures = tiny.plot()
    assert matplotlib.get_backend() == before
    assert list(figures) == ["q_axial", "volumetric_axial"]
    assert all(isinstance(f, Figure) for f in figures.values())
    x, y = figures["q_axial"].axes[0].lines[0].get_data()
    assert np.allclose(x, 100 * tiny.macro["eps_axial"]) and np.allclose(y, tiny.macro["q_Pa"] / 1e6)
    written = tiny.save_plots(tmp_path / "figs")
    assert [p.name for p in written] == ["q_axial.png", "volumetric_axial.png"]  # the report: plot_run
    from matplotlib.image import imread

    assert imread(written[0]).shape[:2] == (432, 600)  # 5 x 3.6 in at 120 dpi
    assert matplotlib.get_backend() == before


@needs_liggghts
@pytest.mark.engine
def test_plotting_imports_no_pyplot(tiny):
    """In a fresh interpreter: opening a run, plotting and saving never import pyplot (the
    module that picks and switches backends)."""
    code = ("import sys, liggchem as lc, liggchem.plots; r = lc.Run.open(sys.argv[1]); r.plot(); "
            "r.save_plots(sys.argv[2]); print('matplotlib.pyplot' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code, str(tiny.path), str(tiny.path / "plots-fresh")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "False"
    assert len(list((tiny.path / "plots-fresh").glob("*.png"))) == 2


# -- a chemistry run ----------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_dissolution_run_chemistry_tables(tmp_path):
    scene = lc.Scene.load("dissolution_calcite_stress", set={
        "cell.n_grains": 80, "shear.axial_strain_end": 0.004, "consolidation.stress": 1e5,
        "shear.confining_stress": 1e5, "consolidation.vel_max": 0.05, "consolidation.rest_ratio": 1e-3,
        "output.plots": False, "consolidation.check_every": 1000,
        "cell.void_ratio": 0.3})  # a denser generated specimen: a short approach of the walls at 100 kPa
    run = lc.run(scene, tmp_path / "diss")
    assert run.status == "finished" and run.chemistry.model == "dissolution"
    assert set(run.chemistry) >= {"diagnostics", "grains"}
    diag = run.chemistry["diagnostics"]
    assert len(diag) == len(run.chunks) and list(diag["chunk"]) == list(range(1, len(diag) + 1))
    assert list(diag["step"]) == list(run.chunks["step_end"])
    grains = run.chemistry["grains"]
    snapshots = grains["chunk"].nunique()
    assert len(grains) == 80 * snapshots and sorted(grains["id"].unique()) == list(range(1, 81))
    assert run.chemistry.attrs["law"] == "stress" and run.chemistry.attrs["mineral"] == "calcite"
    last = grains[grains["chunk"] == grains["chunk"].max()]
    assert last["xi"].mean() == pytest.approx(diag["xi_grain_mean"].iloc[-1], rel=1e-9)
    assert last["xi"].mean() > 0
    assert "phi_axial" in run.plot()
