"""Specimen generation: count, size range, no overlap, exact void ratio, reproducibility."""

import numpy as np
import pytest

from liggchem.errors import SceneError
from liggchem.specimen import generate
from liggchem.liggghts.data import wall_stl, write_data


@pytest.mark.parametrize("n", [20, 50, 600])
def test_count_size_range_no_overlap_void_ratio(n):
    s = generate(n, 0.75e-3, 1.1e-3, 0.54, aspect=2.0, seed=10007)
    assert s.n == n
    assert s.diameters.min() >= 0.75e-3 and s.diameters.max() <= 1.1e-3
    assert s.min_gap() > 0.0
    assert s.void_ratio == pytest.approx(0.54, rel=1e-12)
    assert s.height / s.width == pytest.approx(2.0)
    r = s.diameters / 2
    assert np.all(s.positions[:, 0] - r >= 0) and np.all(s.positions[:, 0] + r <= s.width)
    assert np.all(s.positions[:, 1] - r >= 0) and np.all(s.positions[:, 1] + r <= s.height)


def test_same_seed_same_specimen_other_seed_differs():
    a = generate(200, 0.75e-3, 1.1e-3, 0.54, seed=12345)
    b = generate(200, 0.75e-3, 1.1e-3, 0.54, seed=12345)
    c = generate(200, 0.75e-3, 1.1e-3, 0.54, seed=12347)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.diameters, b.diameters)
    assert not np.allclose(a.diameters, c.diameters)


def test_a_repeated_generation_is_the_same_specimen_in_arrays_of_its_own():
    """The relaxation's result is reused within a process (liggchem.packing.RECENT): the same bits, never
    the same array, and a bounded number kept."""
    from liggchem import packing

    first = generate(200, 1e-3, 1.5e-3, 0.54, seed=7)
    again = generate(200, 1e-3, 1.5e-3, 0.54, seed=7)
    assert np.array_equal(first.positions, again.positions) and first.positions is not again.positions
    again.positions[0, 0] = -1.0  # a caller that edits its copy changes nobody else's
    assert generate(200, 1e-3, 1.5e-3, 0.54, seed=7).positions[0, 0] == first.positions[0, 0] > 0
    for seed in range(packing.RECENT + 2):
        generate(40, 1e-3, 1.5e-3, 0.54, seed=seed)
    assert len(packing._recent) == packing.RECENT


@pytest.mark.slow
def test_unreachable_density_is_refused():
    with pytest.raises(SceneError, match="cell.void_ratio"):
        generate(100, 1e-3, 1e-3, 0.05, seed=12345)


def test_cell_narrower_than_a_grain_is_refused():
    # one grain at e = 0.54 and aspect 2: width = sqrt(1.54 pi/4 / 2) d = 0.78 d < d
    with pytest.raises(SceneError, match="cell.n_grains"):
        generate(1, 1e-3, 1e-3, 0.54, seed=12345)


def test_data_file_granular_and_molecular():
    s = generate(30, 0.75e-3, 1.1e-3, 0.54, seed=12345)
    text = write_data(s, 2650.0, 4, 2, ((-1, 1), (-1, 1), (-1, 1)))
    lines = text.splitlines()
    assert "30 atoms" in lines and "4 atom types" in lines
    atoms = lines[lines.index("Atoms") + 2:]
    first = atoms[0].split()
    # id type diameter density x y z
    assert first[:2] == ["1", "2"] and float(first[2]) == pytest.approx(s.diameters[0])
    assert float(first[6]) == 0.0
    mol = write_data(s, 2650.0, 4, 2, ((-1, 1), (-1, 1), (-1, 1)), molecular=True,
                     bonds=np.array([[1, 1, 2]]), n_bond_types=1)
    assert "1 bonds" in mol and "Bonds" in mol
    row = mol.splitlines()[mol.splitlines().index("Atoms") + 2].split()
    # id type x y z diameter density molecule
    assert float(row[5]) == pytest.approx(s.diameters[0]) and row[7] == "1"


def test_wall_stl_has_two_facets_in_its_plane():
    text = wall_stl(0, 0.01, (-0.02, 0.05), 1e-3, 1)
    assert text.count("facet normal") == 2
    xs = [float(line.split()[1]) for line in text.splitlines() if line.strip().startswith("vertex")]
    assert xs == [0.01] * 6
