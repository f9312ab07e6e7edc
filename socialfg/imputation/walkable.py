"""Walkable prior: where people were seen walking in the training split (beyond the paper).

Choice: the paper imputes anywhere unseen; we also require that people were observed there in
the training split (histogram of all training positions, > 0, dilated by ``dilate_m``), so no one
is imputed inside walls, planters or other places nobody ever walks. With the scene's walls the
dilation is *geodesic*: it spreads through free cells only, never across a wall (a plain disk
dilation put 0.5 m of "walkable" space behind the HERMES corridor walls, where virtual agents
were then imputed).
"""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from socialfg.errors import InputError, ShapeError
from socialfg.types import GridSpec, Obstacles, WalkableMap

logger = logging.getLogger(__name__)

# Cells of a walkable grid at most: 1 km x 1 km at 8 cells/m (64 MB of bool; the largest bundled
# scene, SDD hyang, needs 2.2e5). A larger extent means an outlier position or wrong units.
MAX_GRID_CELLS = 64_000_000


def wall_cells(grid: GridSpec, obstacles: Obstacles) -> NDArray:
    """(H, W) bool: cells a wall segment passes through (segments sampled every quarter cell)."""
    mask = np.zeros(grid.shape, dtype=bool)
    step = 0.25 / grid.cells_per_m
    for a, b in np.asarray(obstacles.segments, dtype=np.float64):
        n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
        pts = a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]
        iy, ix, inside = grid.to_index(pts)
        mask[iy[inside], ix[inside]] = True
    return mask


def walkable_map(positions: NDArray, *, cells_per_m: float = 4.0, dilate_m: float = 0.5,
                 obstacles: Obstacles | None = None) -> WalkableMap:
    """Cells where some training position fell, dilated by a disk of ``dilate_m`` (module docstring).

    Args:
        positions: (N, 2) float64, metres, world frame (all rows of the training split).
        cells_per_m: resolution of the map.
        dilate_m: dilation radius, metres (0 = none).
        obstacles: the scene's walls; given, the dilation does not cross them (geodesic: repeated
            4-neighbour steps through non-wall cells, intersected with the disk dilation) and wall
            cells are walkable only where a training position fell.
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
    n = shape[0] * shape[1]
    if n > MAX_GRID_CELLS:  # an outlier position, not a walkable area: refuse before allocating it
        raise InputError(f"walkable_map: positions span {hi[0] - lo[0]:.4g} m x {hi[1] - lo[1]:.4g} m, a "
                         f"{shape[0]} x {shape[1]} grid at {cells_per_m:g} cells/m ({n:.3g} cells, more than "
                         f"{MAX_GRID_CELLS:.3g}); is a position an outlier?")
    grid = GridSpec(lo, cells_per_m, shape)
    iy, ix, inside = grid.to_index(p)
    mask = np.zeros(shape, dtype=bool)
    mask[iy[inside], ix[inside]] = True
    rad = dilate_m * cells_per_m
    if rad >= 1.0:
        m = int(math.floor(rad))
        dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
        disk = binary_dilation(mask, structure=dy**2 + dx**2 <= rad**2)
        if obstacles is not None and len(obstacles.segments):
            free = ~wall_cells(grid, obstacles)
            cross = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)
            # ceil(rad * sqrt 2) L1 steps cover the Euclidean disk; the disk caps the reach
            geo = binary_dilation(mask, structure=cross, iterations=int(math.ceil(rad * math.sqrt(2))), mask=free)
            mask = (geo & disk) | mask
        else:
            mask = disk
    return WalkableMap(grid, mask)


def walkable_on_grid(walkable: WalkableMap, grid: GridSpec) -> NDArray:
    """(H, W) bool: the walkable map read at the centres of ``grid`` (off its extent: False)."""
    return walkable.lookup(grid.centers().reshape(-1, 2)).reshape(grid.shape)
