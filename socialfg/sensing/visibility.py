"""What the robot could see: the blind-spot grid p(v(x)=0) and each person's visible fraction.

Paper §Crowd Imputation uses the visibility map v(x) (seen-free vs. blind) of the LiDAR scan;
paper §Occlusion Severity counts "the percentage of sensing rays that are occluded for each
pedestrian".
"""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.errors import InputError
from socialfg.sensing.lidar import ray_circle_pairs, ray_layout
from socialfg.types import BlindSpotGrid, GridSpec, Scan

log = logging.getLogger(__name__)

_KEY_DECIMALS = 9  # offsets and angles are matched to 1e-9 when reusing a cached mapping


def local_grid(robot_pos: NDArray, cfg: SensingConfig) -> GridSpec:
    """The square window around the robot shared by every map of one frame (128 x 128 at defaults).

    Args:
        robot_pos: (2,) float64, metres, world frame.
        cfg: sensing config (``window_half_m``, ``cells_per_m``).
    """
    return GridSpec.around(np.asarray(robot_pos, dtype=np.float64), half_size_m=cfg.window_half_m,
                           cells_per_m=cfg.cells_per_m)


class BlindSpotMapper:
    r"""Turns scans into blind-spot grids, caching each cell's range and bearing from the robot.

    The cache holds one geometry, keyed by the grid shape, its cells per metre, the grid origin's
    offset from the robot and the scan's ray layout; grids from :func:`local_grid` always share it,
    so one mapper per robot run computes the per-cell geometry once.

    Choice (paper silent on the rasterisation): a cell is ``seen_free`` when its centre's range
    :math:`\rho` from the robot satisfies ``range_min_m <= rho <= d_i - margin`` for the ray
    ``i`` nearest to the centre's bearing, where ``d_i`` is the ray's return and ``margin`` is one
    cell size, so the cell holding the hit surface (a leg) is never called free. A ray without a
    return (nothing within range, or a dropout) counts as free out to ``range_max_m``. Everything
    else is unseen: cells behind hits and walls, beyond range, outside a partial field of view, and
    cells whose centre is closer than ``range_min_m`` (the robot's own footprint). At the defaults
    the robot stands on a cell corner, so the four cell centres around it are 8.8 cm away, beyond
    ``range_min_m`` = 5 cm, and count as seen.
    """

    def __init__(self, *, cfg: SensingConfig) -> None:
        self._cfg = cfg
        self._key: tuple | None = None
        self._rho: NDArray | None = None
        self._bearing: NDArray | None = None

    def _prepare(self, grid: GridSpec, scan: Scan) -> tuple[NDArray, NDArray, float, bool]:
        a0, step, full = ray_layout(scan.angles)
        offset = grid.origin - scan.pose[:2]
        key = (grid.shape, float(grid.cells_per_m), tuple(np.round(offset, _KEY_DECIMALS)),
               len(scan.angles), round(a0, _KEY_DECIMALS), round(step, 12))
        if key != self._key:
            h, w = grid.shape
            xs = offset[0] + (np.arange(w) + 0.5) / grid.cells_per_m
            ys = offset[1] + (np.arange(h) + 0.5) / grid.cells_per_m
            dx, dy = np.meshgrid(xs, ys)
            self._rho = np.hypot(dx, dy)
            # World bearing of each cell centre from the first ray at heading 0, in [0, 2 pi).
            self._bearing = np.mod(np.arctan2(dy, dx) - a0, 2.0 * np.pi)
            self._key = key
        return self._rho, self._bearing, step, full

    def __call__(self, scan: Scan, grid: GridSpec) -> BlindSpotGrid:
        """The blind-spot grid of ``scan`` on ``grid`` (see the class docstring for the rule)."""
        cfg = self._cfg
        rho, bearing, step, full = self._prepare(grid, scan)
        r = len(scan.angles)
        rel = bearing - np.mod(scan.pose[2], 2.0 * np.pi)  # in (-2 pi, 2 pi)
        rel += np.where(rel < 0.0, 2.0 * np.pi, 0.0)
        idx = np.rint(rel / step).astype(np.int64)
        if full:
            idx[idx >= r] -= r  # a bearing just under 2 pi is nearest to the first ray
            in_fov = True
        else:
            # Within half a step before the first ray still belongs to it.
            idx[np.rint((rel - 2.0 * np.pi) / step) == 0] = 0
            in_fov = idx < r
            idx = np.minimum(idx, r - 1)
        margin = 1.0 / grid.cells_per_m
        reach = np.where(np.isfinite(scan.ranges), scan.ranges - margin, cfg.range_max_m)
        seen = (rho >= cfg.range_min_m) & (rho <= np.minimum(reach, cfg.range_max_m)[idx]) & in_fov
        # float32 per ray first, then one gather (the blind grid stores it as float32)
        returned = np.where(np.isfinite(scan.ranges), scan.ranges, np.inf).astype(np.float32)  # NaN = no return
        shadow = returned[idx]
        if not full:
            shadow[~in_fov] = np.inf
        return BlindSpotGrid(grid=grid, p_unseen=np.where(seen, 0.0, 1.0), seen_free=seen, shadow_range=shadow)


def blind_spot_grid(scan: Scan, grid: GridSpec, *, cfg: SensingConfig,
                    mapper: BlindSpotMapper | None = None) -> BlindSpotGrid:
    """The visibility map p(v(x)=0) of one scan: 0 on seen-free cells, 1 elsewhere.

    See :class:`BlindSpotMapper` for the rule. Pass a ``mapper`` kept across the frames of one
    robot run to reuse its per-cell geometry (about halves the cost).

    Args:
        scan: the LiDAR scan (world-frame pose, robot-frame angles).
        grid: the grid, usually :func:`local_grid` of the robot position.
        cfg: sensing config (``range_min_m``, ``range_max_m``).
        mapper: optional cache; a fresh one is made when omitted.
    Returns:
        BlindSpotGrid with ``p_unseen`` (H, W) in {0, 1} and ``seen_free`` (H, W) bool.
    """
    return (mapper if mapper is not None else BlindSpotMapper(cfg=cfg))(scan, grid)


def person_visibility(scan: Scan, circles: NDArray, owner: NDArray, agent_ids: NDArray, *,
                      cfg: SensingConfig) -> tuple[NDArray, NDArray, NDArray]:
    """Fraction of the rays subtending each person that actually hit that person.

    A ray subtends person ``p`` when, ignoring every occluder, it would enter one of ``p``'s
    circles within ``range_max_m``; it sees ``p`` when ``scan.hit_agent`` is ``p``. This is the
    paper's per-pedestrian ray count (§Occlusion Severity); occluded fraction = 1 - visible_frac.

    Choice: a person no ray subtends (beyond range, or between two rays) gets ``n_subtended`` 0 and
    ``visible_frac`` 0.0 rather than NaN; callers keep only ``n_subtended > 0``.

    Args:
        scan: the scan simulated from these ``circles`` (same pose and time; evenly spaced angles).
        circles: (C, 3) float64 ``[x, y, r]``, metres, world frame.
        owner: (C,) int64 agent id of each circle.
        agent_ids: (P,) int64 distinct ids of the people to score.
        cfg: sensing config (``range_max_m``).
    Returns:
        visible_frac: (P,) float64 in [0, 1].
        n_hit: (P,) int64 rays that hit the person.
        n_subtended: (P,) int64 rays that would hit the person without occluders.
    Raises:
        InputError: ``agent_ids`` has duplicates.
    """
    ids = np.asarray(agent_ids, dtype=np.int64).reshape(-1)
    p = len(ids)
    n_hit = np.zeros(p, dtype=np.int64)
    n_sub = np.zeros(p, dtype=np.int64)
    if p == 0:
        return np.zeros(0), n_hit, n_sub
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    if np.any(sorted_ids[1:] == sorted_ids[:-1]):
        dup = p - len(np.unique(ids))
        raise InputError(f"person_visibility: agent_ids must be distinct, found {dup} duplicates")
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    owner = np.asarray(owner, dtype=np.int64).reshape(-1)
    slot = np.clip(np.searchsorted(sorted_ids, owner), 0, p - 1)
    scored = sorted_ids[slot] == owner
    ray, circle, s = ray_circle_pairs(scan.pose, scan.angles, circles[scored],
                                      range_max_m=cfg.range_max_m)
    person = order[slot[scored]][circle[s <= cfg.range_max_m]]  # index into agent_ids
    ray = ray[s <= cfg.range_max_m]
    # A ray crossing both legs of one person subtends that person once.
    pair = np.unique(ray * p + person)
    ray, person = pair // p, pair % p
    n_sub = np.bincount(person, minlength=p).astype(np.int64)
    n_hit = np.bincount(person[scan.hit_agent[ray] == ids[person]], minlength=p).astype(np.int64)
    frac = np.divide(n_hit, n_sub, out=np.zeros(p), where=n_sub > 0)
    return frac, n_hit, n_sub
