"""The MICP bond watch (``micp.bond_watch``, docs/bondwatch.md): bonds near failure checked inside the
engine, a chunk ended in the step one fails, the co-driver breaking it there.

Pure tests of the model's side (which bonds are watched, the critical length against the model's
own load ratio, what paces the checks between chunks, the bonds the engine found past their
strength); and an engine test through the pipeline on a small treated cell whose bonds break, killed
with SIGKILL after a checkpoint and resumed.
"""

import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import needs_liggghts
from test_bond_overload import MICP as BOND_MICP, _chain as bond_chain, _chunk
from test_checkpoint import assert_contiguous, kill_after_checkpoint
from liggchem import macro
from liggchem import scene as sc
from liggchem.chemistry.micp import kinetics as kin
from liggchem.chemistry.micp.model import WATCH_BREAK_TOLERANCE
from liggchem.errors import SceneError
from liggchem.liggghts import bondwatch

LOOKAHEAD = ["micp.check_lookahead=0.5", "micp.check_min_steps=10"]
MICP = BOND_MICP + LOOKAHEAD


def _chain(*extra, n=4, d=1e-3):
    """The bond-overload tests' chain of bonded grains, with the lookahead the watch works beside."""
    return bond_chain(*LOOKAHEAD, *extra, n=n, d=d)


def test_watched_bonds_are_those_near_failure_and_fail_at_the_length_where_the_model_breaks_them():
    m = _chain("micp.bond_watch=true", "micp.watch_from=0.5", "micp.watch_guard=0")
    assert m.bond_watch() is None  # settled: nothing near failure (and no guards)
    _chunk(m, 1000, [6e4, 2e4, 9e4])
    req = m.bond_watch()
    assert req.bond.tolist() == [0, 2] and req.dims == 2
    assert req.id1.tolist() == [1, 3] and req.id2.tolist() == [2, 4]
    watch = bondwatch.BondWatch.of_bonds(req.id1, req.id2, req.r0, req.k_harmonic, req.capacity, bond=req.bond)
    # a bond stretched to its critical length carries 2 K (r_crit - r0): the model's load ratio 1 there
    fn = np.zeros(m.n_bonds)
    fn[req.bond] = 2 * req.k_harmonic * (watch.r_crit - req.r0)
    assert np.allclose(m.load_ratios(fn, np.zeros(m.n_bonds))[req.bond], 1.0, rtol=1e-12)
    off = _chain("micp.bond_watch=false")
    _chunk(off, 1000, [6e4, 2e4, 9e4])
    assert off.bond_watch() is None


def test_with_guards_every_other_intact_bond_is_guarded_at_its_fraction_of_strength():
    m = _chain("micp.bond_watch=true", "micp.watch_from=0.5", "micp.watch_guard=0.5")
    _chunk(m, 1000, [6e4, 2e4, 2e5])  # bond 2 breaks at this check
    req = m.bond_watch()
    g1, g2, r0, k, capacity, fraction = req.guarded
    assert req.bond.tolist() == [0] and g1.tolist() == [2] and g2.tolist() == [3] and fraction == 0.5
    watch = bondwatch.BondWatch.of_bonds(req.id1, req.id2, req.r0, req.k_harmonic, req.capacity, guarded=req.guarded)
    fn = np.zeros(m.n_bonds)
    fn[1] = 2 * k[0] * (watch.r_guard[0] - r0[0])  # a guarded bond at its guard length: half its strength
    assert np.isclose(m.load_ratios(fn, np.zeros(m.n_bonds))[1], 0.5, rtol=1e-12)
    assert _chain("micp.bond_watch=true", "micp.watch_guard=0").bond_watch() is None  # no guards, nothing watched
    m = _chain("micp.bond_watch=true")
    _chunk(m, 1000, [0.0, 0.0, 0.0])
    settled = m.bond_watch()  # the defaults: nothing watched yet, every bond guarded at half its strength
    assert settled.bond.size == 0 and settled.guarded[0].tolist() == [1, 2, 3] and settled.guarded[5] == 0.5
    assert (settled.lead_steps, settled.guard_every) == (2.0, 50)


def test_watched_bonds_tension_does_not_shorten_the_next_chunk_but_the_others_does():
    # the hand-computed case of tests/test_bond_overload.py: without a watch the next chunk is 12 steps
    plain = _chain("micp.bond_watch=false")
    _chunk(plain, 1000, [5e4, 2e4, 0.0])
    assert _chunk(plain, 1100, [9e4, 8e4, 0.0]).max_next_steps == 12
    watched = _chain("micp.bond_watch=true", "micp.watch_from=0.5")
    _chunk(watched, 1000, [5e4, 2e4, 0.0])
    assert _chunk(watched, 1100, [9e4, 8e4, 0.0]).max_next_steps is None  # both watched, no shear: no cap
    high = _chain("micp.bond_watch=true", "micp.watch_from=0.85")
    _chunk(high, 1000, [5e4, 2e4, 0.0])
    # bond 1 (0.8) is not watched: 0.2 -> 0.8 in 100 steps, 1 after 33 more, half of it
    assert _chunk(high, 1100, [9e4, 8e4, 0.0]).max_next_steps == 16


@pytest.mark.parametrize("setting, ranks, stage_watches, watched", [
    ("auto", 1, True, True),     # the shear stage on one rank
    ("auto", 2, True, False),    # several ranks: every length the loop reads is an MPI reduction
    ("auto", 1, False, False),   # a stage without the watch (cyclic, probe, creep)
    ("true", 2, True, True),     # asked for: watched on any number of ranks
    ("false", 1, True, False),
])
def test_auto_watches_on_one_rank_in_a_stage_that_runs_the_watch(setting, ranks, stage_watches, watched):
    """Unwatched, the lookahead paces every bond's tension: the hand-computed 12 steps of the plain case."""
    m = _chain(f"micp.bond_watch={setting}" if setting != "auto" else "micp.bond_watch='auto'",
               "micp.watch_from=0.5", "micp.watch_guard=0")
    _chunk(m, 1000, [5e4, 2e4, 0.0], ranks=ranks, watch=stage_watches)
    update = _chunk(m, 1100, [9e4, 8e4, 0.0], ranks=ranks, watch=stage_watches)
    assert m.watching is watched
    assert update.max_next_steps == (None if watched else 12)
    assert (m.bond_watch() is not None) is watched


def test_asking_for_the_watch_in_a_stage_without_it_is_refused_naming_the_field():
    with pytest.raises(SceneError) as info:
        sc.load("micp_treated_dense", ["cell.test='cyclic'", "micp.bond_watch=true"])
    assert "micp.bond_watch" in str(info.value) and "'auto' or false" in str(info.value)
    assert sc.load("micp_treated_dense", ["cell.test='cyclic'", "micp.bond_watch='auto'"]).params.bond_watch == "auto"


def test_a_bond_the_engine_found_past_its_strength_breaks_whatever_the_snapshots_last_digit():
    m = _chain("micp.bond_watch=true")
    _chunk(m, 1000, [6e4, 6e4, 6e4])
    m.watch_hit(np.array([1]))
    _chunk(m, 1050, [6e4, 0.9999e5, (1 - 0.5 * WATCH_BREAK_TOLERANCE) * 1e5])
    assert m.intact.tolist() == [True, False, False]
    assert m.break_mode[1:].tolist() == [kin.BOND_TENSILE] * 2 and m.break_step[1:].tolist() == [1050, 1050]
    assert np.isclose(m.break_ratio[1], 0.9999)
    assert m.last["watch_exit"] == 1 and m.last["watch_exits"] == 1
    _chunk(m, 1100, [0.9999e5, 0.0, 0.0])  # not found by the engine this time: it holds
    assert m.intact.tolist() == [True, False, False] and m.last["watch_exit"] == 0
    plain = _chain("micp.bond_watch=false")
    _chunk(plain, 1000, [(1 - 0.5 * WATCH_BREAK_TOLERANCE) * 1e5, 0.0, 0.0])
    assert plain.intact.all()  # without a watch a bond breaks strictly above its strength, as before


def test_the_watch_state_survives_a_checkpoint_and_an_older_checkpoint_loads():
    m = _chain("micp.bond_watch=true")
    _chunk(m, 1000, [6e4, 2e4, 9e4])
    back = _chain("micp.bond_watch=true")
    back.set_state(m.get_state())
    assert back.bond_watch() is None  # the first chunk after a resume runs unwatched (stage and ranks unknown)
    for model in (m, back):
        _chunk(model, 1100, [6.5e4, 2e4, 9.5e4])
    assert back.bond_watch().bond.tolist() == m.bond_watch().bond.tolist() == [0, 2]
    old = {k: v for k, v in m.get_state().items() if k not in ("shear_ratio", "watch_exits")}
    back.set_state(old)
    assert back.watch_exits == 0 and np.all(back.shear_ratio == 0)


def test_the_watch_is_off_by_default_and_its_settings_are_the_measured_ones():
    p = sc.load("micp_treated_dense", []).params
    assert p.bond_watch is False  # docs/bondwatch.md: within 3 % of the strength, but 2.5-3x the CPU time
    assert (p.watch_from, p.watch_near, p.watch_every, p.watch_neighbours, p.watch_guard, p.watch_guard_every,
            p.watch_lead) == (0.3, 0.97, 10, 0, 0.5, 50, 2.0)
    assert sc.load("micp_treated_dense", ["micp.bond_watch='auto'"]).params.bond_watch == "auto"


@pytest.mark.parametrize("override, field, allowed", [
    ("micp.watch_from=0", "micp.watch_from", "> 0"),
    ("micp.watch_from=1.5", "micp.watch_from", "<= 1"),
    ("micp.watch_every=0", "micp.watch_every", ">= 1"),
    ("micp.watch_near=1", "micp.watch_near", "< 1"),
])
def test_bad_watch_values_are_refused_naming_the_field(override, field, allowed):
    with pytest.raises(SceneError) as info:
        sc.load(None, MICP + [override])
    assert info.value.field == field
    assert allowed in str(info.value) and "\n" not in str(info.value)


QUICK = ["cell.n_grains=80", "shear.axial_strain_end=0.01", "output.plots=false",
         "consolidation.stress=1e5", "consolidation.vel_max=0.05", "consolidation.check_every=1000",
         "consolidation.rest_ratio=1e-3", "micp.settle_steps=500", "micp.tensile_strength=2e5",
         "micp.shear_strength=2e5", 'micp.preset="calibrated"', "micp.bond_watch=true", "output.checkpoint_every=4"]
"""The calibrated 80-grain cell, bonds weakened to break within 1 % of axial strain (~15 of 140)."""


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_killed_inside_a_watched_chunk_the_run_resumes_and_every_watch_exit_breaks_its_bond_there(tmp_path, stage1_store):
    """kill -9 once checkpoint 4 exists and a chunk after it has ended (the engine then runs the next
    chunk, inside the watch's loop when a bond is watched); the resumed run ends, its tables are
    contiguous, and every chunk the watch ended (before and after the kill) broke its bond at that
    step within 1 % of its strength."""
    run = tmp_path / "run"
    t0 = time.monotonic()
    manifest = kill_after_checkpoint(run, QUICK, index=4, scene="micp_treated_dense",
                                     extra=("--stage1-cache", str(stage1_store)))
    resumed = subprocess.run([sys.executable, "-m", "liggchem", "run", "--quiet", "--resume", str(run)],
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert time.monotonic() - t0 < 180
    every = int(macro.read_macro_csv(run / "macro.csv")["step"].diff().iloc[1])
    assert_contiguous(run, every)
    with h5py.File(run / "results.h5", "r") as f:
        d = {k: f["chemistry/diagnostics"][k][()] for k in ("step", "watch_exit", "watched_bonds")}
        ratio = f["chemistry/bonds/break_load_ratio"][()]
        at = f["chemistry/bonds/break_step"][()]
        mode = f["chemistry/bonds/break_mode"][()]
    exits = d["step"][d["watch_exit"] == 1]
    assert exits.size >= 2 and d["watched_bonds"].max() >= 1
    assert (exits > manifest["step"]).any(), "no chunk after the resume was ended by the watch"
    for step in exits:
        here = (at == step) & (mode == kin.BOND_TENSILE)
        assert here.any(), f"the watch ended the chunk at step {step} but no bond broke there"
        assert 1 - WATCH_BREAK_TOLERANCE <= ratio[here].min() <= 1.01
