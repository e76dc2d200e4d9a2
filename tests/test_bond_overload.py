"""When bonds are looked at: the MICP lookahead that ends a chunk where a bond is predicted to fail.

Pure tests of the model's cap (hand-computed loads), of growth applied in quanta, of the overload
recorded at break and of the scene options; and an engine test on the small treated cell of
tests/test_micp_servo.py: the lookahead breaks bonds at a lower overload than chunks planned by
the adaptive coupling alone (the behaviour before it, ``micp.check_lookahead = 0``).
"""

import h5py
import numpy as np
import pandas as pd
import pytest

from conftest import needs_liggghts
from liggchem import scene as sc
from liggchem.chemistry.contract import ChunkData, SetBondCoefficients, ShearContext
from liggchem.chemistry.micp.model import GROWTH_QUANTUM, CementChemistry
from liggchem.chemistry.micp.schema import Micp
from liggchem.errors import SceneError
from test_micp_servo import CELL

MICP = ['chemistry.model="micp"', 'micp.preset="paper"', "micp.chemical_duration=0", "micp.shear_stiffness=false",
        "micp.tensile_strength=1e5", "micp.bond_watch=false"]
"""The lookahead's own arithmetic: without the bond watch (on by default), which takes the watched bonds'
tension off the lookahead (tests/test_micp_watch.py)."""


def _chain(*extra, n=4, d=1e-3):
    m = CementChemistry(sc.load(None, MICP + list(extra)))
    m.create_bonds(np.column_stack([np.arange(n) * d, np.zeros(n)]), np.full(n, d))
    return m


def _chunk(m, step, sigma, chunk_time=1e-4, ranks=1, watch=True):
    """After-chunk update of a chain whose bonds carry the tensile stresses ``sigma`` (Pa), in a stage
    that runs the bond watch (``watch``, the shear's) on ``ranks`` MPI ranks."""
    area = 2 * m.radius * m.thickness
    bonds = pd.DataFrame({"bond_type": m.bond_types, "force_N": np.asarray(sigma, dtype=float) * area})
    ctx = ShearContext(m.scene, m.derived, 0, 0.06, 0.03, m.diameters, ranks=ranks, watch=watch)
    return m.after_chunk(ctx, ChunkData(step, bonds=bonds), chunk_time)


def test_defaults_are_the_measured_choice_and_the_scenes_use_them():
    assert (Micp.model_fields["check_lookahead"].default, Micp.model_fields["check_min_steps"].default) == (0.5, 20)
    for name in ("micp_treated_dense", "micp_treated_loose", "micp_untreated_dense", "micp_untreated_loose"):
        p = sc.load(name, []).params
        assert (p.check_lookahead, p.check_min_steps) == (0.5, 20)


@pytest.mark.parametrize("override, field, allowed", [
    ("micp.check_lookahead=-0.1", "micp.check_lookahead", ">= 0"),
    ("micp.check_lookahead=1.5", "micp.check_lookahead", "<= 1"),
    ("micp.check_min_steps=0", "micp.check_min_steps", ">= 1"),
    ("micp.check_min_steps=2.5", "micp.check_min_steps", "integer"),
])
def test_bad_lookahead_values_are_refused_naming_the_field(override, field, allowed):
    with pytest.raises(SceneError) as info:
        sc.load(None, MICP + [override])
    assert info.value.field == field
    assert allowed in str(info.value) and "\n" not in str(info.value)


def test_the_next_chunk_ends_before_the_fastest_approaching_bond_reaches_its_strength():
    m = _chain("micp.check_lookahead=0.5", "micp.check_min_steps=10")  # strength 1e5 Pa
    assert _chunk(m, 1000, [5e4, 2e4, 0.0]).max_next_steps == 500  # 0.5 after 1000 steps: 1000 more to 1, half
    # bond 1 rose 0.2 -> 0.8 in 100 steps (reaches 1 in 33 more), bond 0 0.5 -> 0.9 (25 more): 12 steps
    assert _chunk(m, 1100, [9e4, 8e4, 0.0]).max_next_steps == 12
    assert _chunk(m, 1112, [9.9e4, 8e4, 0.0]).max_next_steps == 10  # 0.9 -> 0.99 in 12 steps: 1 more; the floor
    assert _chunk(m, 1122, [9.0e4, 7e4, 0.0]).max_next_steps is None  # nothing rising: chunks as planned
    off = _chain("micp.check_lookahead=0")
    assert _chunk(off, 1000, [5e4, 2e4, 0.0]).max_next_steps is None


def test_overload_at_break_is_kept_per_bond_and_through_a_checkpoint():
    m = _chain()
    _chunk(m, 1000, [5e4, 5e4, 5e4])
    _chunk(m, 1100, [1.3e5, 5e4, 1.07e5])
    assert np.allclose(m.bond_table()["break_load_ratio"], [1.3, np.nan, 1.07], equal_nan=True)
    back = _chain()
    back.set_state(m.get_state())
    assert np.allclose(back.break_ratio, m.break_ratio, equal_nan=True) and back.check_step == 1100
    old = {k: v for k, v in m.get_state().items() if k not in ("break_ratio", "check_step")}
    back.set_state(old)  # a checkpoint from before the lookahead: nothing known broke at a measured overload
    assert np.isnan(back.break_ratio).all() and back.check_step == m.step_now


def test_with_the_lookahead_growth_is_sent_in_quanta_not_every_short_chunk():
    clock = ["micp.chemical_duration=1e5"]
    on, off = _chain(*clock), _chain(*clock, "micp.check_lookahead=0")
    per_second = off.growth(off.calcite(off.acceleration * 1e-6))[0] / off.spring_growth - 1  # over 1 us
    short = 0.2 * GROWTH_QUANTUM / per_second * 1e-6  # five such chunks grow the springs by one quantum

    def sent(m):
        return [any(isinstance(i, SetBondCoefficients) for i in _chunk(m, 100 * (k + 1), [1e4] * 3, short).intents)
                for k in range(7)]

    assert all(sent(off))  # before: every chunk re-sends every bond's coefficient
    flags = sent(on)
    assert sum(flags) == 1 and not any(flags[:4])
    assert on.spring_growth < off.spring_growth and on.spring_growth / off.spring_growth > 1 - GROWTH_QUANTUM


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_lookahead_breaks_bonds_closer_to_their_strength_than_planned_chunks(tmp_path, stage1_store):
    import liggchem as lc

    over, chunks = {}, {}
    for look in (0, 0.5):
        out = tmp_path / f"look{look}"
        lc.run(lc.Scene.load("micp_treated_dense", set=[*CELL, f"micp.check_lookahead={look}",
                                                        "micp.bond_watch=false"]), out,
               stage1_cache=stage1_store)
        with h5py.File(out / "results.h5", "r") as f:
            ratio = f["chemistry/bonds/break_load_ratio"][()]
            over[look] = ratio[np.isfinite(ratio)]
            chunks[look] = f["chunks/step_end"][()] - f["chunks/step_start"][()]
    assert over[0].size >= 3 and over[0.5].size >= 3  # bonds broke in both
    assert np.all(over[0.5] >= 1.0) and np.all(over[0] >= 1.0)  # a bond breaks over its strength, never under
    assert over[0.5].max() < over[0].max() - 0.02
    assert (chunks[0][:-1] >= 100).all() and (chunks[0.5][:-1] < 100).any()  # below shear.min_chunk_steps: only with it
