"""The creep stage's pure parts: the dissolution model's chemical step against its own advance, and
C_alpha over the late decades (no engine)."""

import numpy as np
import pandas as pd
import pytest

from liggchem.chemistry.contract import Chemistry, ChunkData, ShearContext
from liggchem.chemistry.dissolution.model import DissolutionChemistry
from liggchem.testtypes.creep import fabric_deviator, secondary_compression
import liggchem as lc


def contacts(n: int, rng) -> pd.DataFrame:
    """A random contact table of ``n`` grains: every grain touches two others, forces 0.2-3 N."""
    i = np.arange(1, n + 1)
    rows = [(a, b) for a in i for b in (a % n + 1, (a + 2) % n + 1) if a < b]
    id1, id2 = np.array(rows).T
    f = rng.uniform(0.2, 3.0, id1.size)
    return pd.DataFrame({"id1": id1, "id2": id2, "fnx": f, "fny": 0.0 * f, "fnz": 0.0 * f,
                         "delta": f / 4.6e5})


@pytest.mark.parametrize("sets", [
    [],
    ['dissolution.law="deformation"'],
    ['dissolution.bookkeeping="per_contact"'],
    ['dissolution.law="deformation"', 'dissolution.bookkeeping="per_contact"'],
    ['dissolution.combine="mean_xi"', 'dissolution.mass_split="own_mass"'],
])
def test_chemical_step_keeps_the_change_within_the_tolerance_and_is_not_loose(sets):
    scene = lc.Scene.load("oedometer", set=["cell.n_grains=60", *sets])
    rng = np.random.default_rng(7)
    diam = rng.uniform(0.75e-3, 1.1e-3, 60)
    table = contacts(60, rng)
    for tol in (0.001, 0.02, 0.2):
        changes = {}
        for factor in (1.0, 4.0):
            chem = DissolutionChemistry(scene)
            ctx = ShearContext(scene, chem.derived, 0, 0.01, 0.005, diam)
            chem.after_consolidation(ctx)
            data = ChunkData(10, contacts=table)
            for _ in range(3):  # from a partly dissolved state, too
                dt = chem.chemical_step(ctx, data, tol)
                assert 0 < dt < np.inf
                update = chem.advance_chemical(ctx, data, factor * dt)
                changes.setdefault(factor, []).append(update.change)
        assert max(changes[1.0]) <= tol * (1 + 1e-9)
        assert max(changes[4.0]) > tol  # the step is the tolerance's, not a tiny safe one


def test_no_chemistry_sets_no_limit_and_changes_nothing():
    scene = lc.Scene.load("oedometer_baseline", set=["cell.n_grains=60"])
    chem = Chemistry()
    ctx = ShearContext(scene, None, 0, 0.01, 0.005, np.ones(60))
    assert chem.chemical_step(ctx, ChunkData(1), 0.02) is None
    assert chem.advance_chemical(ctx, ChunkData(1), 1e6).intents == []


def test_dissolution_step_is_unlimited_once_every_grain_is_gone():
    scene = lc.Scene.load("oedometer", set=["cell.n_grains=60"])
    rng = np.random.default_rng(3)
    chem = DissolutionChemistry(scene)
    ctx = ShearContext(scene, chem.derived, 0, 0.01, 0.005, rng.uniform(0.75e-3, 1.1e-3, 60))
    chem.after_consolidation(ctx)
    data = ChunkData(10, contacts=contacts(60, rng))
    chem.advance_chemical(ctx, data, 1e12)  # far past xi = 1
    assert chem.xi.max() == 1.0 and np.isfinite(chem.target).all()
    assert chem.chemical_step(ctx, data, 0.02) == np.inf


def test_c_alpha_is_the_slope_of_the_last_decade():
    t = np.logspace(2, 8, 61)
    e = np.where(t < 1e7, 0.30 - 0.001 * np.log10(t), 0.30 - 0.001 * 7 - 0.02 * (np.log10(t) - 7))
    c, t_from, n = secondary_compression(t, e, 1.0)
    assert c == pytest.approx(0.02, rel=1e-9) and t_from == pytest.approx(1e7) and n == 11
    c2, _, _ = secondary_compression(t, e, 6.0)   # over everything: between the two slopes
    assert 0.001 < c2 < 0.02
    assert np.isnan(secondary_compression(np.array([0.0, 1.0]), np.array([0.3, 0.3]))[0])


def test_fabric_deviator_signs():
    vertical = pd.DataFrame({"x1": [0.0], "y1": [0.0], "z1": [0.0], "x2": [0.0], "y2": [1.0], "z2": [0.0]})
    horizontal = vertical.assign(x2=1.0, y2=0.0)
    assert fabric_deviator(vertical, False) == 1.0 and fabric_deviator(horizontal, False) == -1.0
    up3 = vertical.assign(y2=0.0, z2=1.0)
    assert fabric_deviator(up3, True) == 1.0 and fabric_deviator(vertical, True) == -0.5


@pytest.mark.parametrize("test,fixed", [("oedometer", {"left", "right", "bottom"}),
                                        ("oedometer_3d", {"left", "right", "front", "back", "bottom"})])
@pytest.mark.slow
def test_creep_deck_holds_lateral_walls_and_bottom_and_loads_the_top(test, fixed):
    from liggchem import testtypes
    from liggchem.liggghts import deck as dk

    sets = ["cell.n_grains=100", f"cell.test='{test}'", "creep.vertical_stress=2e6"]  # a deck, no engine: few grains
    if test == "oedometer_3d":
        sets.append("cell.void_ratio=1.0")
    scene = lc.Scene.load("oedometer", set=sets)
    deck = testtypes.deck(scene)
    assert dk.CREEP in deck.files and dk.SHEAR not in deck.files
    lines = [line.split() for line in deck.files[dk.CREEP].splitlines() if line and not line.startswith("#")]
    capped = {w[1] for w in lines if w[:1] == ["fix_modify"] and w[2:] == ["servo/vel_max", "1e-300"]}
    assert capped == fixed                                       # every wall but the top platen held
    assert ["variable", "sig_ax", "equal", "2000000"] in lines   # the platen's target: sigma_v
    top = [w for w in lines if w[:2] == ["fix_modify", "top"]]
    assert top == [["fix_modify", "top", "servo/vel_max", "0.25"]]  # stage 1's cap (sigma_v above sigma0)
    low = testtypes.deck(scene.with_values(**{"creep.vertical_stress": 1.25e5})).files[dk.CREEP]
    assert "fix_modify      top servo/vel_max 0.0625" in low       # scaled down below sigma0: the loop gain stays
    main = deck.files[dk.MAIN]
    assert "include         in.creep" in main and "in.shear" not in main
    assert deck.meta["test"] == test and deck.meta["sigma_v_Pa"] == 2e6
