"""walkable_map / walkable_on_grid: the scene prior (beyond the paper)."""
import numpy as np
import pytest

from socialfg.errors import InputError, ShapeError
from socialfg.imputation import walkable_map, walkable_on_grid
from socialfg.types import GridSpec


def test_positions_are_walkable_and_dilated():
    xs = np.linspace(0, 10, 200)
    pos = np.stack([xs, np.full_like(xs, 2.0)], 1)  # a line at y = 2
    wm = walkable_map(pos, cells_per_m=4, dilate_m=0.5)
    assert np.all(wm.lookup(pos))
    assert np.all(wm.lookup(np.array([[5.0, 2.4], [5.0, 1.6]])))
    assert not np.any(wm.lookup(np.array([[5.0, 3.5], [5.0, 0.5], [50.0, 2.0]])))


def test_on_grid():
    pos = np.array([[0.0, 0.0], [1.0, 1.0]])
    wm = walkable_map(pos, cells_per_m=4, dilate_m=0.0)
    grid = GridSpec.around(np.zeros(2), half_size_m=2, cells_per_m=8)
    m = walkable_on_grid(wm, grid)
    assert m.shape == grid.shape and m.dtype == bool
    iy, ix, _ = grid.to_index(pos)
    assert np.all(m[iy, ix])
    assert m.sum() < 0.1 * m.size


def test_bad_inputs():
    with pytest.raises(ShapeError):
        walkable_map(np.zeros((3, 3)))
    with pytest.raises(InputError):
        walkable_map(np.zeros((0, 2)))
