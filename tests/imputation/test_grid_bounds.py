"""Outlier positions that pass the loaders' bound still cannot allocate an absurd grid."""
import numpy as np
import pytest

from socialfg.errors import InputError
from socialfg.imputation.walkable import MAX_GRID_CELLS, walkable_map


def test_walkable_map_refuses_an_absurd_extent_before_allocating():
    pts = np.array([[0.0, 0.0], [5.0, 3.0], [9e4, 9e4]])  # one point 127 km away
    with pytest.raises(InputError, match="outlier") as info:
        walkable_map(pts, cells_per_m=8.0)
    assert "\n" not in str(info.value)


def test_walkable_map_still_builds_a_large_real_site():
    side = np.sqrt(MAX_GRID_CELLS) / 8.0 * 0.9  # just under the bound at 8 cells/m
    w = walkable_map(np.array([[0.0, 0.0], [side, side]]), cells_per_m=8.0, dilate_m=0.0)
    assert w.mask.sum() == 2
