r"""The occupancy map q(x) of hidden people, paper Eq. marginalized-2 and Eq. product_p(ties).

.. math::

    q(x) = p(v(x)=0) \sum_k \phi_k(x)\, p(o \mid v=0, c=c_k, Z), \qquad
    p(o \mid v=0, c=c_k, Z) = \sigma\big(a L_k(x) + b\big),

    L_k(x) = \sum_{z_i \in c_k} \log \tilde p_S(\delta(z_i, x)) + \sum_{z_j \notin c_k} \log \tilde p_A(\delta(z_j, x)),

where :math:`\tilde p_\tau` are the mean-one, sensor-prefiltered tie maps of
:class:`socialfg.ties.lookup.TieLookup` and the sums run over agents within ``r_max`` of x
(paper Alg. 1, lines 6-17).

Choice: the paper's product is only "proportional to" a probability. With mean-one maps
``L = 0`` means "no information"; a logistic :math:`\sigma(aL + b)` fitted on the training split
(:mod:`socialfg.imputation.calibration`) turns it into one. The default ``a = 1, b = 0`` gives
``s / (1 + s)`` for the tie score ``s = exp(L)``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

from socialfg.config import ImputationConfig
from socialfg.errors import ShapeError
from socialfg.imputation.shadow import SHADOW_FEATURES, shadow_features, squared_distances
from socialfg.ties.lookup import TieLookup
from socialfg.types import BlindSpotGrid, Calibration, Communities, Detections, GridSpec, OccupancyGrid

logger = logging.getLogger(__name__)

STILL_SPEED_MPS: Final = 0.1  # below this a detection's heading comes from its community
#: The first context features of a cell (beyond the paper): what a calibration with 3 context
#: coefficients uses (every model learned before the shadow features).
BASE_CONTEXT_FEATURES: Final = ("dist_nearest_m", "log1p_count_2m", "dist_robot_m")
#: Context features of a cell, in the order of ``Calibration.context``: the base ones, then the scan's
#: shadow (:mod:`socialfg.imputation.shadow`, ``imputation.shadow_features``). A calibration holds
#: the coefficients of the first 3 or of all of them.
CONTEXT_FEATURES: Final = BASE_CONTEXT_FEATURES + SHADOW_FEATURES
CONTEXT_COUNT_RADIUS_M: Final = 2.0
CONTEXT_MAX_DIST_M: Final = 8.0  # distances are capped here (the LiDAR range)


def context_features(grid: GridSpec, det_pos: NDArray, robot_pos: NDArray, cells: NDArray | None = None, *,
                     n: int = len(BASE_CONTEXT_FEATURES), shadow_range: NDArray | None = None) -> NDArray:
    r"""(n, H, W) context of every cell, or (n, len(cells)) of the flat ``cells``: what the robot
    sees around it (beyond the paper); the first ``n`` of :data:`CONTEXT_FEATURES`.

    1. distance to the nearest detection, metres, capped at :data:`CONTEXT_MAX_DIST_M`;
    2. :math:`\log(1 + n)`, n = detections within :data:`CONTEXT_COUNT_RADIUS_M` of the cell;
    3. distance to the robot, metres, capped at :data:`CONTEXT_MAX_DIST_M`;
    4. with ``n = len(CONTEXT_FEATURES)``: the scan's shadow at the cell
       (:func:`socialfg.imputation.shadow.shadow_features`, from ``shadow_range``).

    Why: measured on HERMES training robots, the log tie product :math:`L` alone does not predict
    the hidden occupancy (correlation 0.02, because it sums over however many agents are near, so
    it mostly counts them); with the count beside it, and the two distances, the calibrated q's
    held-out log loss drops from 0.683 (constant) to 0.553 (docs/choices.md). The shadow features:
    docs/choices.md, "Shadow features".

    Raises:
        ShapeError: ``n`` is neither 3 nor ``len(CONTEXT_FEATURES)``, or the shadow is asked for
            without ``shadow_range`` (a blind grid not made from a scan).
    """
    nb = len(BASE_CONTEXT_FEATURES)
    if n not in (nb, len(CONTEXT_FEATURES)):
        raise ShapeError(f"context_features: {n} features asked for; there are {nb} or {len(CONTEXT_FEATURES)} "
                         f"({', '.join(CONTEXT_FEATURES)})")
    if n > nb and shadow_range is None:
        raise ShapeError("context_features: the shadow features need the blind grid's shadow_range "
                         "(BlindSpotGrid made from a scan)")
    if n > nb and np.shape(shadow_range) != grid.shape:
        raise ShapeError(f"context_features: shadow_range {np.shape(shadow_range)} != grid {grid.shape}")
    flat = np.arange(grid.shape[0] * grid.shape[1]) if cells is None else np.asarray(cells, dtype=np.int64)
    c = grid.centers().reshape(-1, 2)[flat]  # each cell's features are computed alone: the same values as on the full grid
    p = np.asarray(det_pos, dtype=np.float64).reshape(-1, 2)
    out = np.empty((n, len(c)))
    if len(p):
        d2 = squared_distances(c, p)
        out[0] = np.minimum(np.sqrt(d2.min(axis=1)), CONTEXT_MAX_DIST_M)
        out[1] = np.log1p((d2 <= CONTEXT_COUNT_RADIUS_M**2).sum(axis=1))
    else:
        out[0] = CONTEXT_MAX_DIST_M
        out[1] = 0.0
    out[2] = np.minimum(np.linalg.norm(c - np.asarray(robot_pos, dtype=np.float64).reshape(1, 2), axis=1),
                        CONTEXT_MAX_DIST_M)
    if n > nb:
        out[nb:] = shadow_features(c, p, robot_pos, np.asarray(shadow_range).ravel()[flat])
    return out if cells is not None else out.reshape(n, *grid.shape)


def logit_offset(calibration: Calibration, grid: GridSpec, det_pos: NDArray,
                 robot_pos: NDArray | None, cells: NDArray | None = None,
                 shadow_range: NDArray | None = None) -> float | NDArray:
    """The calibrated logit's offset: ``b``, plus ``sum_i context[i] * feature_i(x)`` (H, W) when the
    calibration has context coefficients (:func:`context_features`; 3 of them, or every one of
    :data:`CONTEXT_FEATURES`, which needs ``shadow_range``).

    ``cells``: flat (row-major) indices of the cells whose offset is needed (q's ``base > 0``: q
    is 0 elsewhere whatever the offset); the other cells get ``b`` alone. None = every cell.

    Raises:
        ShapeError: a calibration with context coefficients but no ``robot_pos``, a coefficient
            count that is neither 3 nor ``len(CONTEXT_FEATURES)``, or shadow coefficients without
            ``shadow_range``.
    """
    coef = tuple(calibration.context)
    if not coef or not any(coef):
        return float(calibration.b)
    if robot_pos is None:
        raise ShapeError("occupancy: this calibration uses context features; pass robot_pos")
    if len(coef) not in (len(BASE_CONTEXT_FEATURES), len(CONTEXT_FEATURES)):
        raise ShapeError(f"occupancy: Calibration.context has {len(coef)} coefficients, expected "
                         f"{len(BASE_CONTEXT_FEATURES)} ({', '.join(BASE_CONTEXT_FEATURES)}) or "
                         f"{len(CONTEXT_FEATURES)} (with the shadow features)")
    coef_arr = np.asarray(coef, dtype=np.float64)
    n = len(coef)
    if cells is None:
        return float(calibration.b) + np.tensordot(
            coef_arr, context_features(grid, det_pos, robot_pos, n=n, shadow_range=shadow_range), axes=1)
    out = np.full(grid.shape, float(calibration.b))
    if len(cells):
        out.ravel()[cells] = float(calibration.b) + np.tensordot(
            coef_arr, context_features(grid, det_pos, robot_pos, cells=cells, n=n, shadow_range=shadow_range), axes=1)
    return out


def q_support(blind: BlindSpotGrid, walkable: NDArray | None, cfg: ImputationConfig) -> NDArray:
    """(H, W) bool: the cells where q can be above 0, before the body exclusion of the detections
    (``p_unseen > 0``, and walkable when the prior is used): :func:`build_state`'s ``base > 0``
    lies inside it, so the territories are only needed there (``build_communities(cells=)``)."""
    out = np.asarray(blind.p_unseen) > 0
    if walkable is not None and cfg.use_walkable:
        out &= np.asarray(walkable, dtype=bool)
    return out


def agent_headings(vel: NDArray, labels: NDArray, community_velocity: NDArray) -> NDArray:
    """Heading of each agent, for rotating its tie maps (paper Eq. social-tie, :math:`R_i`).

    Choice: ``arctan2`` of the agent's velocity; an agent slower than :data:`STILL_SPEED_MPS`
    takes its community's velocity direction, or no heading (NaN: the direction-free tie maps of
    :class:`~socialfg.ties.lookup.TieLookup`) if the community is still too. A fixed angle there
    would be an axis of the world frame, and q would not turn with the scene.

    Args:
        vel: (M, 2) float64, m/s, world frame.
        labels: (M,) int64 community of each agent.
        community_velocity: (K, 2) float64, m/s, world frame.
    Returns:
        (M,) float64, radians, world frame; NaN = no heading.
    """
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    head = np.arctan2(vel[:, 1], vel[:, 0])
    still = np.hypot(vel[:, 0], vel[:, 1]) < STILL_SPEED_MPS
    if np.any(still):
        cv = np.asarray(community_velocity, dtype=np.float64).reshape(-1, 2)[labels[still]]
        head[still] = community_headings(cv)
    return head


def community_headings(velocity: NDArray) -> NDArray:
    """(K,) heading of a virtual agent of each community: its velocity's direction, or no heading
    (NaN) for a community slower than :data:`STILL_SPEED_MPS` (as :func:`agent_headings`)."""
    velocity = np.asarray(velocity, dtype=np.float64).reshape(-1, 2)
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    return np.where(speed < STILL_SPEED_MPS, np.nan, np.arctan2(velocity[:, 1], velocity[:, 0]))


def exclusion_cells(grid: GridSpec, pos: NDArray, radius_m: float) -> NDArray:
    """Flat indices of the grid cells whose centre lies within ``radius_m`` of any of ``pos``.

    Args:
        grid: the grid.
        pos: (P, 2) float64, metres, world frame.
        radius_m: metres.
    Returns:
        (n,) int64 flat indices ``iy * W + ix`` (may repeat).
    """
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    if radius_m <= 0 or len(pos) == 0:
        return np.zeros(0, dtype=np.int64)
    h, w = grid.shape
    cpm = grid.cells_per_m
    m = int(math.ceil(radius_m * cpm)) + 1
    dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
    iy = np.floor((pos[:, 1] - grid.origin[1]) * cpm).astype(np.int64)[:, None] + dy.ravel()[None]
    ix = np.floor((pos[:, 0] - grid.origin[0]) * cpm).astype(np.int64)[:, None] + dx.ravel()[None]
    cx = grid.origin[0] + (ix + 0.5) / cpm
    cy = grid.origin[1] + (iy + 0.5) / cpm
    near = (cx - pos[:, 0:1]) ** 2 + (cy - pos[:, 1:2]) ** 2 <= radius_m**2
    keep = near & (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
    return (iy * w + ix)[keep]


@dataclass
class OccupancyState:
    r"""Working state of Alg. 1: the per-community log products and q (mutable, one per hypothesis).

    Attributes:
        grid: the grid.
        lookup: the tie rasters.
        L: (K', H, W) float64, :math:`L_k(x)` (Alg. 1 lines 6-17 in log form), computed on the
            cells where ``base > 0`` when the state is built and 0 elsewhere (q is 0 there whatever
            L is; :meth:`add_agent` adds its box everywhere).
        phi: (K', H, W) float64 territories :math:`\phi_k` (read-only, shared).
        phi_half, phi_sum_half: ``phi / 2`` and its sum over k (for the tanh form of the sigmoid).
        base: (H, W) float64, ``p_unseen * walkable``, 0 within ``min_separation_m`` of any agent.
        q: (H, W) float64 in [0, 1].
        velocity: (K', 2) float64, m/s, community velocities.
        heading: (K',) float64, radians, heading given to a virtual agent of each community (NaN =
            none: a still community, :func:`community_headings`).
        a, b: calibration: slope, and the logit offset (a float, or (H, W) with context features,
            computed where ``base > 0`` and ``calibration.b`` elsewhere).
        min_separation_m: body exclusion radius, metres.
        active: ``(row0, row1, col0, col1)`` bounding box of ``base > 0`` (q is 0 outside).
        excl_offsets: (n, 2) int64 ``(dy, dx)`` of the cells within ``min_separation_m`` of a cell
            centre (the body exclusion of a virtual agent).

    Choice: with no detections (K = 0) there is a single pseudo-community (K' = 1) with
    ``L = 0``, ``phi = 1`` and zero velocity, so q is the calibrated prior ``sigma(b)`` in the unseen
    walkable region and virtual agents still constrain each other through their strong ties.
    """

    grid: GridSpec
    lookup: TieLookup
    L: NDArray
    phi: NDArray
    phi_half: NDArray
    phi_sum_half: NDArray
    base: NDArray
    q: NDArray
    velocity: NDArray
    heading: NDArray
    a: float
    b: float | NDArray
    min_separation_m: float
    active: tuple[int, int, int, int] = (0, 0, 0, 0)
    excl_offsets: NDArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    claim_offsets: NDArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    claim_overlap: NDArray = field(default_factory=lambda: np.zeros(0))
    claim_subtract: bool = False
    claimed: NDArray | None = None
    _scratch: NDArray | None = None

    def copy(self) -> "OccupancyState":
        """A copy whose mutable maps (``L``, ``base``, ``q``) are independent."""
        return OccupancyState(self.grid, self.lookup, self.L.copy(), self.phi, self.phi_half,
                              self.phi_sum_half, self.base.copy(),
                              self.q.copy(), self.velocity, self.heading, self.a, self.b,
                              self.min_separation_m, self.active, self.excl_offsets,
                              self.claim_offsets, self.claim_overlap, self.claim_subtract,
                              None if self.claimed is None else self.claimed.copy())

    def _b_block(self, r0: int, r1: int, c0: int, c1: int) -> float | NDArray:
        return self.b if np.isscalar(self.b) else self.b[r0:r1, c0:c1]

    def add_agent(self, iy: int, ix: int, community: int, claim: float = 0.0) -> None:
        r"""Add a virtual agent at the centre of cell ``(iy, ix)`` and update the maps there.

        Alg. 1, line 24 ("update q for all x (lines 6-17)"), done incrementally: the agent's log
        tie map (strong for its community, absent for the others) is added to each ``L_k`` on the
        square of cells it reaches, and q is recomputed on that square only. Cells within
        ``min_separation_m`` of it get ``base = q = 0`` (body exclusion).

        Choice (beyond the paper), the claim of a virtual agent on what it explains. Without it the
        loop keeps stacking agents on one hidden person wherever q stays above eps_s; ``claim = 0``
        gives the paper's update alone.

        * ``"kernel"`` target (q = E[occupancy map of the hidden people]): the virtual agents' own
          occupancy :math:`\min(1, \sum_v e^{-d_v^2/2\sigma^2})` (``claimed`` holds the sum) is
          subtracted from q, so q is the occupancy not yet explained and the next agent is placed only
          where it still lowers the expected squared error (see ``calibration.py``).
        * ``"disk"`` target (q = P(hidden person within r)): a virtual agent placed where q =
          ``claim`` accounts for that person with probability ``claim``, so nearby q becomes
          ``q(x) (1 - claim * o(d))`` with ``o(d)`` the overlap fraction of two radius-r disks.
        """
        h, w = self.grid.shape
        box = self.lookup.centered_box(self.grid.cells_per_m, float(self.heading[community]))
        m = (box.shape[1] - 1) // 2
        r0, r1 = max(iy - m, 0), min(iy + m + 1, h)
        c0, c1 = max(ix - m, 0), min(ix + m + 1, w)
        bs = box[:, r0 - iy + m:r1 - iy + m, c0 - ix + m:c1 - ix + m]
        self.L[:, r0:r1, c0:c1] += bs[1]
        self.L[community, r0:r1, c0:c1] += bs[2]
        ey = iy + self.excl_offsets[:, 0]
        ex = ix + self.excl_offsets[:, 1]
        ok = (ey >= 0) & (ey < h) & (ex >= 0) & (ex < w)
        self.base[ey[ok], ex[ok]] = 0.0
        if claim > 0 and len(self.claim_offsets):
            cy = iy + self.claim_offsets[:, 0]
            cx = ix + self.claim_offsets[:, 1]
            ok = (cy >= 0) & (cy < h) & (cx >= 0) & (cx < w)
            if self.claim_subtract:
                if self.claimed is None:
                    self.claimed = np.zeros((h, w))
                self.claimed[cy[ok], cx[ok]] += self.claim_overlap[ok]
            else:
                self.base[cy[ok], cx[ok]] *= 1.0 - min(claim, 1.0) * self.claim_overlap[ok]
        # q only changes where base > 0: clip the block to the bounding box of that region.
        a0, a1, b0, b1 = self.active
        r0, r1, c0, c1 = max(r0, a0), min(r1, a1), max(c0, b0), min(c1, b1)
        if r1 <= r0 or c1 <= c0:
            return
        kk = self.L.shape[0]
        if self._scratch is None or self._scratch.shape[1] < 2 * m + 1:
            self._scratch = np.empty((kk, 2 * m + 1, 2 * m + 1))
        _q(self.L[:, r0:r1, c0:c1], self.phi_half[:, r0:r1, c0:c1], self.phi_sum_half[r0:r1, c0:c1],
           self.base[r0:r1, c0:c1], 0.5 * self.a, 0.5 * self._b_block(r0, r1, c0, c1), out=self.q[r0:r1, c0:c1],
           scratch=self._scratch[:, :r1 - r0, :c1 - c0])
        if self.claimed is not None:
            blk = self.q[r0:r1, c0:c1]
            blk -= np.minimum(self.claimed[r0:r1, c0:c1], 1.0)
            np.maximum(blk, 0.0, out=blk)


def _q(L: NDArray, phi_half: NDArray, phi_sum_half: NDArray, base: NDArray, a_half: float,
       b_half: float | NDArray, *, out: NDArray, scratch: NDArray | None = None) -> None:
    r"""Eq. product_p(ties) on a block: ``base * sum_k phi_k * sigmoid(a L_k + b)`` into ``out``.

    Uses :math:`\sigma(z) = (1 + \tanh(z/2)) / 2` (no overflow, faster than ``expit``).
    """
    t = np.multiply(L, a_half, out=scratch)
    t += b_half
    np.tanh(t, out=t)
    t *= phi_half
    np.sum(t, axis=0, out=out)
    out += phi_sum_half
    out *= base


def build_state(detections: Detections, communities: Communities, blind: BlindSpotGrid,
                lookup: TieLookup, calibration: Calibration, *, cfg: ImputationConfig,
                walkable: NDArray | None = None, robot_pos: NDArray | None = None) -> OccupancyState:
    """The maps of Eq. product_p(ties) for the detections alone (Alg. 1, lines 5-17).

    Args and Raises: as :func:`occupancy_map`.
    Returns:
        the state, ready for the sampling loop of Alg. 1.
    """
    grid = blind.grid
    h, w = grid.shape
    m = len(detections)
    labels = np.asarray(communities.labels, dtype=np.int64)
    if len(labels) != m:
        raise ShapeError(f"occupancy_map: {m} detections but {len(labels)} community labels")
    if communities.grid.shape != grid.shape:
        raise ShapeError(f"occupancy_map: territory grid {communities.grid.shape} != blind grid {grid.shape}")
    k = communities.k
    if k == 0 and m > 0:
        raise ShapeError(f"occupancy_map: {m} detections but no communities")
    if m and (labels.min() < 0 or labels.max() >= k):
        raise ShapeError(f"occupancy_map: labels must lie in [0, {k}), found [{labels.min()}, {labels.max()}]")
    if k == 0:
        phi = np.ones((1, h, w))
        velocity = np.zeros((1, 2))
    else:
        phi = np.asarray(communities.territory, dtype=np.float64)
        velocity = np.asarray(communities.velocity, dtype=np.float64)
    kk = len(phi)
    heading = community_headings(velocity)

    # Alg. 1, line 5: q <- p(v = 0); times the walkable prior; body exclusion around each agent.
    base = np.array(blind.p_unseen, dtype=np.float64)
    if walkable is not None and cfg.use_walkable:
        wk = np.asarray(walkable, dtype=bool)
        if wk.shape != grid.shape:
            raise ShapeError(f"occupancy_map: walkable shape {wk.shape} != grid {grid.shape}")
        base *= wk
    base.ravel()[exclusion_cells(grid, detections.pos, cfg.min_separation_m)] = 0.0
    cells = np.flatnonzero(base.ravel() > 0)

    # Alg. 1, lines 6-17 in log form: L_k = sum_i log T_i^k, T_i^k = strong if c(z_i) = k else absent,
    # split as L_k = sum_i log A_i + sum_{i in c_k} (log S_i - log A_i) so each agent is visited once.
    # Only on the cells where base > 0 (about 5 % of a dense frame's grid): q is 0 elsewhere.
    L = np.zeros((kk, h, w))
    if m and cfg.tie_evidence and len(cells):
        L.reshape(kk, -1)[:, cells] = detection_logs_at(
            grid, lookup, detections.pos, agent_headings(detections.vel, labels, velocity), labels, kk, cells)
    a, b = float(calibration.a), logit_offset(calibration, grid, detections.pos, robot_pos, cells=cells,
                                              shadow_range=blind.shadow_range)
    phi_half = 0.5 * phi
    phi_sum_half = phi_half.sum(axis=0)
    q = np.zeros((h, w))
    if len(cells):
        q_live = np.empty(len(cells))
        b_live = b if np.isscalar(b) else np.asarray(b).ravel()[cells]
        _q(L.reshape(kk, -1)[:, cells], phi_half.reshape(kk, -1)[:, cells], phi_sum_half.ravel()[cells],
           base.ravel()[cells], 0.5 * a, 0.5 * b_live, out=q_live)
        q.ravel()[cells] = q_live
    rows = np.flatnonzero(base.any(axis=1))
    cols = np.flatnonzero(base.any(axis=0))
    active = (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1) if len(rows) else (0, 0, 0, 0)
    mx = int(math.ceil(cfg.min_separation_m * grid.cells_per_m))
    ey, ex = np.mgrid[-mx:mx + 1, -mx:mx + 1]
    near = (ex / grid.cells_per_m) ** 2 + (ey / grid.cells_per_m) ** 2 <= cfg.min_separation_m**2
    excl = np.stack([ey[near], ex[near]], axis=1).astype(np.int64) if cfg.min_separation_m > 0 else np.zeros((0, 2), np.int64)
    subtract = calibration.target == "kernel"
    if subtract:
        claim_off, claim_ov = _gaussian_claim_kernel(grid.cells_per_m, calibration.kernel_sigma_m)
    else:
        claim_off, claim_ov = _claim_kernel(grid.cells_per_m, calibration.label_radius_m)
    return OccupancyState(grid, lookup, L, phi, phi_half, phi_sum_half, base, q, velocity, heading, a, b,
                          cfg.min_separation_m, active, excl, claim_off, claim_ov, subtract)


def _gaussian_claim_kernel(cells_per_m: float, sigma_m: float) -> tuple[NDArray, NDArray]:
    """Cell offsets (n, 2) and the evaluation kernel exp(-d^2 / 2 sigma^2) (n,), down to 1e-2."""
    reach = sigma_m * math.sqrt(2 * math.log(100.0))
    m = int(math.ceil(reach * cells_per_m))
    dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
    d2 = (dy**2 + dx**2) / cells_per_m**2
    keep = d2 <= reach**2
    return np.stack([dy[keep], dx[keep]], axis=1).astype(np.int64), np.exp(-d2[keep] / (2 * sigma_m**2))


def disk_overlap_fraction(d: NDArray, r: float) -> NDArray:
    """Area of the intersection of two radius-``r`` disks whose centres are ``d`` apart, over pi r^2."""
    d = np.minimum(np.asarray(d, dtype=np.float64), 2 * r)
    inter = 2 * r**2 * np.arccos(d / (2 * r)) - 0.5 * d * np.sqrt(np.maximum(4 * r**2 - d**2, 0.0))
    return inter / (np.pi * r**2)


def _claim_kernel(cells_per_m: float, radius_m: float) -> tuple[NDArray, NDArray]:
    """Cell offsets (n, 2) within 2r and their disk-overlap fractions (n,) (see ``add_agent``)."""
    if radius_m <= 0:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    m = int(math.ceil(2 * radius_m * cells_per_m))
    dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
    d = np.hypot(dy, dx) / cells_per_m
    keep = d < 2 * radius_m
    return np.stack([dy[keep], dx[keep]], axis=1).astype(np.int64), disk_overlap_fraction(d[keep], radius_m)


def detection_logs_at(grid: GridSpec, lookup: TieLookup, pos: NDArray, head: NDArray, labels: NDArray,
                      kk: int, cells: NDArray) -> NDArray:
    """(K', n) L_k of the detections at the flat ``cells`` (Alg. 1 lines 6-17 in log form).

    The same sums as :func:`detection_logs` (the reference, every cell): each cell adds its
    agents' terms in agent order from 0 with ``bincount``, so the values are the same numbers;
    only the (agent, cell) pairs within reach are looked up (:meth:`TieLookup.cell_pair_values`).
    """
    n = len(cells)
    agent, cell, ls, la = lookup.cell_pair_values(grid, pos, head, cells)
    absent = np.bincount(cell, weights=la, minlength=n)
    diff = np.bincount(np.asarray(labels, dtype=np.int64)[agent] * n + cell, weights=ls - la, minlength=kk * n)
    return diff.reshape(kk, n) + absent[None, :]


def detection_logs(grid: GridSpec, lookup: TieLookup, pos: NDArray, head: NDArray, labels: NDArray,
                   kk: int) -> NDArray:
    """(K', H, W) L_k of the detections on every cell (Alg. 1 lines 6-17 in log form).

    ``L_k = sum_i log A_i + sum_{i in c_k} (log S_i - log A_i)``, so each agent is looked up once;
    the sums are scattered with ``bincount`` on a grid padded by the disk radius (no masking).
    The reference of :func:`detection_logs_at`, which :func:`build_state` uses.
    """
    h, w = grid.shape
    off = lookup.disk_offsets(grid.cells_per_m)
    pad = int(np.abs(off).max())
    iy, ix, ls, la = lookup.grid_disk_values(grid, pos, head)
    near = (iy >= -pad) & (iy < h + pad) & (ix >= -pad) & (ix < w + pad)
    if not np.all(near):  # disks entirely off the grid
        iy, ix, ls, la, labels = iy[near], ix[near], ls[near], la[near], labels[near]
    hp2, wp2 = h + 4 * pad, w + 4 * pad
    cell = (iy + 2 * pad) * wp2 + (ix + 2 * pad)
    idx = cell[:, None] + (off[:, 0] * wp2 + off[:, 1])[None, :]
    hw2 = hp2 * wp2
    absent = np.bincount(idx.ravel(), weights=la.ravel(), minlength=hw2)
    idx += (labels * hw2)[:, None]
    diff = np.bincount(idx.ravel(), weights=(ls - la).ravel(), minlength=kk * hw2)
    full = diff.reshape(kk, hp2, wp2) + absent.reshape(1, hp2, wp2)
    return np.ascontiguousarray(full[:, 2 * pad:2 * pad + h, 2 * pad:2 * pad + w])


def occupancy_map(detections: Detections, communities: Communities, blind: BlindSpotGrid,
                  lookup: TieLookup, calibration: Calibration, *, cfg: ImputationConfig,
                  walkable: NDArray | None = None, robot_pos: NDArray | None = None) -> OccupancyGrid:
    r"""q(x) = p(o(x)=1 | Z), paper Eq. marginalized-2 and Eq. product_p(ties).

    .. math:: q(x) = p_{unseen}(x)\, w(x) \sum_k \phi_k(x)\, \sigma\big(a L_k(x) + b\big)

    Only cells within ``r_max`` of an agent get that agent's term (paper: "we only consider the
    agents within a radius r_max"); the cost is O(M x disk cells).

    Choices: ``w`` is the walkable prior (:mod:`socialfg.imputation.walkable`, beyond the paper;
    ignored when ``walkable`` is None or ``cfg.use_walkable`` is false); q is 0 within
    ``cfg.min_separation_m`` of a detection (a detected body leaves no room for a hidden one);
    headings as in :func:`agent_headings`; the sensor model is the single Gaussian of ``lookup``
    (``detections.cov`` is not used).

    Args:
        detections: M detections (positions and velocities, world frame).
        communities: labels (M,), velocities (K, 2) and territories (K, H, W) on ``blind.grid``.
        blind: p(v(x)=0) on the grid.
        lookup: tie rasters.
        calibration: logistic ``a, b`` (and context coefficients: :func:`logit_offset`).
        cfg: imputation settings (``min_separation_m``, ``use_walkable``).
        walkable: (H, W) bool or None.
        robot_pos: (2,) metres; needed by a calibration with context features.
    Returns:
        q on ``blind.grid``, in [0, 1].
    Raises:
        ShapeError: labels, grids or walkable mask that do not match.
    """
    state = build_state(detections, communities, blind, lookup, calibration, cfg=cfg, walkable=walkable,
                        robot_pos=robot_pos)
    return OccupancyGrid(blind.grid, state.q)
