"""Walkable prior: where people were seen walking in the training split (beyond the paper).

Choice: the paper imputes anywhere unseen; we also require that people were observed there in
the training split (histogram of all training positions, > 0, dilated by ``dilate_m``), so no one
is imputed inside walls, planters or other places nobody ever walks.
"""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from socialfg.errors import InputError, ShapeError
from socialfg.types import GridSpec, WalkableMap

logger = logging.getLogger(__name__)


def walkable_map(positions: NDArray, *, cells_per_m: float = 4.0, dilate_m: float = 0.5) -> WalkableMap:
    """Cells where some training position fell, dilated by a disk of ``dilate_m``.

    Args:
        positions: (N, 2) float64, metres, world frame (all rows of the training split).
        cells_per_m: resolution of the map.
        dilate_m: dilation radius, metres (0 = none).
    Returns:
        the walkable map; its grid covers the positions plus ``dilate_m`` and one cell.
    Raises:
        ShapeError: positions not (N, 2) or non-finite.
        InputError: no positions or non-positive ``cells_per_m``.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ShapeError(f"walkable_map: positions must have shape (N, 2), found {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ShapeError("walkable_map: positions contain NaN or inf")
    if len(p) == 0:
        raise InputError("walkable_map: no positions")
    if not cells_per_m > 0:
        raise InputError(f"walkable_map: cells_per_m must be > 0, found {cells_per_m}")
    margin = max(dilate_m, 0.0) + 1.0 / cells_per_m
    lo = p.min(axis=0) - margin
    hi = p.max(axis=0) + margin
    shape = (int(math.ceil((hi[1] - lo[1]) * cells_per_m)), int(math.ceil((hi[0] - lo[0]) * cells_per_m)))
    grid = GridSpec(lo, cells_per_m, shape)
    iy, ix, inside = grid.to_index(p)
    mask = np.zeros(shape, dtype=bool)
    mask[iy[inside], ix[inside]] = True
    rad = dilate_m * cells_per_m
    if rad >= 1.0:
        m = int(math.floor(rad))
        dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
        mask = binary_dilation(mask, structure=dy**2 + dx**2 <= rad**2)
    return WalkableMap(grid, mask)


def walkable_on_grid(walkable: WalkableMap, grid: GridSpec) -> NDArray:
    """(H, W) bool: the walkable map read at the centres of ``grid`` (off its extent: False)."""
    return walkable.lookup(grid.centers().reshape(-1, 2)).reshape(grid.shape)
