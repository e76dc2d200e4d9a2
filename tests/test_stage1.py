"""The stage-1 cache: a consolidated state reused by a later run with the same stage-1 input."""

import h5py
import numpy as np
import pytest

from conftest import needs_liggghts, small_scene_overrides
from liggchem import macro
from liggchem import driver
from liggchem.liggghts.bonded import CONSOLIDATED_DATA
from liggchem.testtypes import deck as build
from liggchem.pipeline.progress import Progress
from liggchem.liggghts.engine import Profile
from liggchem.scene import derive, load
from liggchem.pipeline.stage1 import Stage1Cache, group, key
from liggchem.specimen import generate

MICP = small_scene_overrides(n=80, strain=0.004) + [
    "consolidation.stress=1e5", "shear.confining_stress=1e5", "consolidation.vel_max=0.05",
    "consolidation.rest_ratio=1e-3", 'chemistry.model="micp"', "micp.chemical_duration=0",
    "micp.settle_steps=500"]


def _files(overrides):
    scene = load(None, overrides)
    c = scene.cell
    specimen = generate(c.n_grains, c.d_min, c.d_max, c.void_ratio, c.aspect, c.seed)
    return build(scene, specimen, derive(scene)).files


def test_key_follows_the_stage1_input_and_ignores_comments_and_later_stages():
    base = _files(MICP)
    k = key(base, ["write_data x"], Profile())
    assert len(k) == 32
    assert key(_files(MICP + ["micp.t_treat=86400", "shear.axial_strain_end=0.01"]), ["write_data x"],
               Profile()) == k  # treatment and shear do not touch stage 1
    renamed = dict(base)
    renamed["in.setup"] = "# another scene name\n" + base["in.setup"]
    assert key(renamed, ["write_data x"], Profile()) == k
    assert key(_files(MICP + ["consolidation.stress=2e5"]), ["write_data x"], Profile()) != k
    assert key(_files(MICP + ["cell.seed=7"]), ["write_data x"], Profile()) != k
    assert key(base, ["write_data y"], Profile()) != k
    assert key(base, ["write_data x"], Profile(np=2)) != k


def test_key_ignores_the_shear_with_dense_sampling_on():
    """The shear's sample interval follows its strain; stage 1's must not, or no later stage shares."""
    def files(*extra):
        scene = load("micp_treated_dense", ["cell.n_grains=60", *extra])
        c = scene.cell
        return build(scene, generate(c.n_grains, c.d_min, c.d_max, c.void_ratio, c.aspect, c.seed),
                     derive(scene)).files

    base = key(files(), ["write_data x"], Profile())
    for later in ("shear.axial_strain_end=0.02", "shear.inertial_number=5e-4", "micp.t_treat=86400"):
        assert key(files(later), ["write_data x"], Profile()) == base, later


def test_key_ignores_the_models_contact_compute():
    """The baseline and every chemistry of a set share one consolidated state: only the contact
    compute's columns differ in their stage-1 decks, and it changes no number."""
    def deck(name, extra=()):
        scene = load(name, ["cell.n_grains=60", "numerics.n_classes=16", *extra])
        c = scene.cell
        specimen = generate(c.n_grains, c.d_min, c.d_max, c.void_ratio, c.aspect, c.seed)
        from liggchem.chemistry.contract import for_scene

        return build(scene, specimen, derive(scene), contact_compute=for_scene(scene).contact_keywords).files

    base, stress, deformation = (deck("paper_biaxial"), deck("dissolution_calcite_stress"),
                                 deck("dissolution_calcite_deformation"))
    assert "pair/gran/local" not in base["in.setup"] and "pair/gran/local" in stress["in.setup"]
    keys = {key(files, ["write_restart x"], Profile()) for files in (base, stress, deformation)}
    assert len(keys) == 1
    assert key(deck("paper_biaxial", ["consolidation.friction=0.1"]), ["write_restart x"], Profile()) not in keys


def test_group_separates_stage1_settings_only():
    a, b = load(None, MICP), load(None, MICP + ["micp.t_treat=86400"])
    assert group(a) == group(b)
    assert group(a) != group(load(None, MICP + ["consolidation.friction=0.5"]))


def test_store_is_atomic_and_keeps_the_first_entry(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "a.txt").write_text("first")
    cache = Stage1Cache(tmp_path / "cache", ("a.txt",))
    cache.store("k1", run, ["LIGGCHEM_CONSOLIDATED 10 1"], "log.liggghts")
    (run / "a.txt").write_text("second")
    cache.store("k1", run, ["other"], "log.liggghts")
    out = tmp_path / "out"
    out.mkdir()
    assert cache.fetch("k1", out, "log.x") == ["LIGGCHEM_CONSOLIDATED 10 1"]
    assert (out / "a.txt").read_text() == "first"
    assert cache.fetch("missing", out, "log.x") is None
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.startswith(".")]  # no temporary left


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_a_cached_state_gives_the_run_that_consolidates_by_itself(tmp_path):
    cache = tmp_path / "cache"
    first = driver.run(load(None, MICP), tmp_path / "first", progress=Progress(None), stage1_cache=cache)
    later = MICP + ["micp.t_treat=86400"]
    hit = driver.run(load(None, later), tmp_path / "hit", progress=Progress(None), stage1_cache=cache)
    own = driver.run(load(None, later), tmp_path / "own", progress=Progress(None))
    attrs = {}
    for name in ("first", "hit", "own"):
        with h5py.File(tmp_path / name / "results.h5") as f:
            attrs[name] = dict(f.attrs)
    assert not attrs["first"]["stage1_from_cache"] and attrs["hit"]["stage1_from_cache"]
    assert not attrs["own"]["stage1_from_cache"]
    assert attrs["hit"]["stage1_cache_key"] == attrs["first"]["stage1_cache_key"]
    assert len(list(cache.iterdir())) == 1
    assert (tmp_path / "hit" / CONSOLIDATED_DATA).read_bytes() == (tmp_path / "own" / CONSOLIDATED_DATA).read_bytes()
    assert hit.consolidation_steps == own.consolidation_steps == first.consolidation_steps > 0
    assert hit.porosity_consolidated == own.porosity_consolidated
    a = macro.read_macro_csv(tmp_path / "hit" / "macro.csv")
    b = macro.read_macro_csv(tmp_path / "own" / "macro.csv")
    assert len(a) == len(b) > 3
    np.testing.assert_array_equal(a["q_Pa"].to_numpy(), b["q_Pa"].to_numpy())
    np.testing.assert_array_equal(a["eps_vol"].to_numpy(), b["eps_vol"].to_numpy())


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_a_one_session_model_starts_from_a_stored_restart_bit_for_bit(tmp_path):
    """Dissolution keeps one engine session: runs sharing a store all shear from the stored restart."""
    common = small_scene_overrides(n=80, strain=0.004) + ["numerics.n_classes=4"]
    cache = tmp_path / "cache"
    scene = load("dissolution_calcite_stress", common + ["dissolution.chemical_duration=6e6"])
    first = driver.run(scene, tmp_path / "first", progress=Progress(None), stage1_cache=cache)
    entries = [p for p in cache.iterdir() if not p.name.startswith(".")]
    assert len(entries) == 1 and (entries[0] / "stage1.restart").is_file()
    other = load("dissolution_calcite_stress", common + ["dissolution.chemical_duration=3e6"])
    driver.run(other, tmp_path / "other", progress=Progress(None), stage1_cache=cache)  # same stage 1
    assert [p.name for p in cache.iterdir() if not p.name.startswith(".")] == [entries[0].name]
    hit = driver.run(scene, tmp_path / "hit", progress=Progress(None), stage1_cache=cache)
    own = driver.run(scene, tmp_path / "own", progress=Progress(None))
    with h5py.File(tmp_path / "hit" / "results.h5", "r") as f:
        assert f.attrs["stage1_from_cache"] == 1
    with h5py.File(tmp_path / "first" / "results.h5", "r") as f:
        assert f.attrs["stage1_from_cache"] == 0
    assert hit.consolidation_steps == own.consolidation_steps == first.consolidation_steps > 0
    a = (tmp_path / "first" / "macro.csv").read_text()
    b = (tmp_path / "hit" / "macro.csv").read_text()
    assert a.count("\n") > 5 and a == b  # the storing run and a later one: bit for bit
    # consolidating in the same engine differs at round-off level only (module doc of pipeline.session)
    x, y = macro.read_macro_csv(tmp_path / "own" / "macro.csv"), macro.read_macro_csv(tmp_path / "hit" / "macro.csv")
    assert len(x) == len(y) and x["step"].tolist() == y["step"].tolist()
    dq = float((x["q_Pa"] - y["q_Pa"]).abs().max() / x["q_Pa"].abs().max())
    assert dq < 1e-3
