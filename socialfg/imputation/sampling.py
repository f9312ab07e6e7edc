r"""Sampling imputed crowds, paper §Sampling an Imputed Crowd and Alg. 1 (alg:crowd-pred-init).

For each hypothesis h the virtual agents are drawn one at a time from q (restricted to the
``r_nav`` disk around the robot), moved to the local maximum of q within ``r_s``, given the
community :math:`\arg\max_k \phi_k(x_s)` and its velocity, and q is updated, until
:math:`\max q \le \epsilon_s` within ``r_nav`` of the robot.
"""
from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from socialfg.config import ImputationConfig
from socialfg.errors import ShapeError
from socialfg.imputation.gate import gate_open
from socialfg.imputation.kernel import HAVE_NUMBA, sample_hypothesis
from socialfg.imputation.occupancy import build_state, disk_overlap_fraction
from socialfg.ties.lookup import TieLookup
from socialfg.types import (BlindSpotGrid, Calibration, Communities, Detections, GridSpec, Hypothesis,
                            OccupancyGrid)

logger = logging.getLogger(__name__)


def disk_cells(grid: GridSpec, center: NDArray, radius_m: float) -> NDArray:
    """(n,) int64 flat indices of the grid cells whose centre lies within ``radius_m`` of ``center``."""
    c = np.asarray(center, dtype=np.float64).reshape(2)
    xs, ys = grid.xs(), grid.ys()
    dx2 = (xs - c[0]) ** 2
    dy2 = (ys - c[1]) ** 2
    inside = dy2[:, None] + dx2[None, :] <= radius_m**2
    return np.flatnonzero(inside)


def _disk_offsets(radius_cells: float) -> NDArray:
    """(n, 2) int64 ``(dy, dx)`` with ``dy^2 + dx^2 <= radius^2``."""
    m = int(math.floor(radius_cells))
    dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
    keep = dy**2 + dx**2 <= radius_cells**2
    return np.stack([dy[keep], dx[keep]], axis=1).astype(np.int64)


class _UpdateTables:
    """Per-offset tables of a virtual agent's update, on the square of cells it can change.

    Rows cover dy in [-m, m] (m = the tie box radius), columns dx in [-mx, mx] (mx = the widest of
    the tie box, the body exclusion and the claim, at most the grid width), flattened row-major,
    plus one trailing 0 (False) entry that every cell outside the square reads (:meth:`offsets`).
    Values outside the agent's tie disk / exclusion / claim radius are 0 (False), as in
    ``OccupancyState.add_agent``.
    """

    def __init__(self, state, lookup: TieLookup, calibration: Calibration, cfg: ImputationConfig,
                 *, width: int) -> None:
        cpm = state.grid.cells_per_m
        self.lookup, self.state, self.cpm = lookup, state, cpm
        self.m = lookup.box_radius(cpm)
        excl2 = (cfg.min_separation_m * cpm) ** 2
        reach2 = float(np.max(np.sum(state.claim_offsets**2, axis=1))) if cfg.claim and len(state.claim_offsets) else 0.0
        reach = max(self.m, int(math.ceil(math.sqrt(max(excl2, reach2)))))
        self.mx = min(max(width, self.m), reach)  # no two cells of the grid are farther apart than its width
        self.row = 2 * self.mx + 1
        self.n = (2 * self.m + 1) * self.row  # the index of the trailing 0 entry
        dy, dx = np.mgrid[-self.m:self.m + 1, -self.mx:self.mx + 1]
        d2 = (dy * dy + dx * dx).astype(np.float64)
        self.exclusion = np.append((d2 <= excl2).ravel(), False)
        self.subtract = False
        self.claim = None
        if reach2 > 0:
            near = d2 <= reach2
            if state.claim_subtract:
                sig2 = (calibration.kernel_sigma_m * cpm) ** 2
                self.claim = np.append(np.where(near, np.exp(-d2 / (2 * sig2)), 0.0).ravel(), 0.0)
                self.subtract = True
            else:
                r = calibration.label_radius_m
                self.claim = np.append(np.where(near, disk_overlap_fraction(np.sqrt(d2) / cpm, r), 0.0).ravel(), 0.0)
        self._boxes: dict[int, tuple[NDArray, NDArray]] = {}

    def offsets(self, dy: NDArray, dx: NDArray) -> NDArray:
        """Table indices of cells at ``(dy, dx)`` from the agent (``|dy| <= m``); a cell outside
        the square gets the trailing 0 entry."""
        o = (dy + self.m) * self.row + (dx + self.mx)
        o[np.abs(dx) > self.mx] = self.n
        return o

    def box(self, community: int) -> tuple[NDArray, NDArray]:
        """Flat (absent, strong - absent) log tie maps of a virtual agent of ``community``."""
        out = self._boxes.get(community)
        if out is None:
            box = self.lookup.centered_box(self.cpm, float(self.state.heading[community]))
            m, mx = self.m, self.mx
            square = np.zeros((2, 2 * m + 1, self.row))
            square[:, :, mx - m:mx + m + 1] = box[1:3]
            out = (np.append(square[0].ravel(), 0.0), np.append(square[1].ravel(), 0.0))
            self._boxes[community] = out
        return out


def impute(detections: Detections, communities: Communities, blind: BlindSpotGrid, lookup: TieLookup,
           calibration: Calibration, *, robot_pos: NDArray, cfg: ImputationConfig,
           walkable: NDArray | None = None, rng: np.random.Generator, gate: bool | None = None,
           robot_heading: float = 0.0) -> tuple[OccupancyGrid, list[Hypothesis]]:
    r"""Occlusion-aware crowd imputation, paper Alg. 1: q once, then H sampled crowds.

    Choices where the paper is silent:

    * draws are restricted to cells within ``cfg.r_nav_m`` of the robot, with probability
      proportional to q (cumulative sum over that disk, in the robot-frame order of
      :func:`draw_order`, so that a seed draws the same cells whichever way the scene is turned);
      the local-maximum search (radius ``cfg.r_s_m``) may leave the disk, and a tie in q within
      1e-12 goes to the cell first in that order;
    * at most ``cfg.max_virtual`` virtual agents per hypothesis;
    * with ``cfg.draw_min_q`` > 0 (not the paper, which is 0; default 0.5; ``calibration.draw_min_q``
      instead when the model has its own, :func:`socialfg.learning.model.fit_training_gate`) only cells with q above it are drawn
      (a precision-first draw: the paper draws from every cell in proportion to q, so most agents
      land where q is small even while the loop runs on q's maximum above ``eps_s``);
    * within a hypothesis q is only kept up to date within ``r_nav + r_s`` of the robot (the
      only cells the loop reads);
    * q is set to 0 within ``cfg.min_separation_m`` of each new agent (body exclusion), and stays
      0 there for the rest of the hypothesis;
    * hypothesis h uses the h-th child of ``rng.spawn(cfg.hypotheses)``, so results depend only on
      the generator's state, not on the order of the work;
    * ``Hypothesis.error`` is :math:`-\sum_s \log q(x_s)` over the chosen cells (lower = more
      probable; 0 for an empty hypothesis); ``Hypothesis.cov`` is ``sensor_sigma_m^2 I``;
    * with no detections (K = 0) virtual agents get community 0 (the pseudo-community of
      :class:`~socialfg.imputation.occupancy.OccupancyState`) and zero velocity.

    Args:
        detections: M detections.
        communities: their labels, velocities (K, 2) and territories (K, H, W).
        blind: p(v(x)=0) on the grid.
        lookup: tie rasters (:class:`socialfg.ties.lookup.TieLookup`).
        calibration: logistic ``a, b`` of :func:`socialfg.imputation.occupancy.occupancy_map`.
        robot_pos: (2,) float64, metres, world frame.
        robot_heading: radians, world frame: the bearing origin of the draw order (the robot's
            heading; with the default 0 the draws follow the world's axes, equal in distribution).
        cfg: ``eps_s``, ``r_s_m``, ``r_nav_m``, ``hypotheses``, ``max_virtual``,
            ``sensor_sigma_m``, ``min_separation_m``, ``use_walkable``.
        walkable: (H, W) bool or None.
        rng: random generator (its children seed the hypotheses).
        gate: apply the imputation gate (:mod:`socialfg.imputation.gate`, threshold
            ``calibration.gate_min_density``); None = ``cfg.gate``. Closed at this frame: the
            ``cfg.hypotheses`` hypotheses are empty and no sampling is done.
    Returns:
        q before any virtual agent (the occupancy map of the detections), and ``cfg.hypotheses``
        hypotheses.
    Raises:
        ShapeError: inputs that do not match (see ``occupancy_map``).
    """
    robot_pos = np.asarray(robot_pos, dtype=np.float64).reshape(-1)
    if robot_pos.shape != (2,):
        raise ShapeError(f"impute: robot_pos must have shape (2,), found {robot_pos.shape}")
    if calibration.draw_min_q is not None:  # the model's own floor, chosen with its gate
        cfg = replace(cfg, draw_min_q=calibration.draw_min_q)
    grid = blind.grid
    h, w = grid.shape
    # Alg. 1, lines 1-4 (ties, communities, territories, velocities) are the caller's inputs.
    # Alg. 1, lines 5-17: q for the detections alone.
    state0 = build_state(detections, communities, blind, lookup, calibration, cfg=cfg, walkable=walkable,
                         robot_pos=robot_pos)
    q0 = OccupancyGrid(grid, state0.q.copy())
    use_gate = cfg.gate if gate is None else gate
    if use_gate and not gate_open(detections.pos, robot_pos, threshold=calibration.gate_min_density,
                                  r_nav_m=cfg.r_nav_m):
        return q0, [Hypothesis(h, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros((0, 2, 2)))
                    for h in range(cfg.hypotheses)]

    # The loop only reads q within r_nav + r_s of the robot, and q = 0 wherever base = 0: keep the
    # maps of those "active" cells only, as flat arrays (same arithmetic as OccupancyState.add_agent).
    reach_m = cfg.r_nav_m + cfg.r_s_m
    act = disk_cells(grid, robot_pos, reach_m)
    act = act[state0.base.ravel()[act] > 0]
    logger.debug("impute: %d active cells", len(act))
    ay, ax = np.divmod(act, w)
    cpm = grid.cells_per_m
    c = np.asarray(robot_pos)
    in_nav = ((ax + 0.5) / cpm + grid.origin[0] - c[0]) ** 2 + ((ay + 0.5) / cpm + grid.origin[1] - c[1]) ** 2 \
        <= cfg.r_nav_m**2
    kk = state0.L.shape[0]
    # phi is a soft kNN vote: few communities have phi > 0 at a cell. Keep only those T (exact).
    phi_act = state0.phi.reshape(kk, -1)[:, act]
    n_t = max(1, int((phi_act > 0).sum(axis=0).max())) if len(act) else 1
    top = np.argsort(-phi_act, axis=0, kind="stable")[:n_t]  # (T, n_a) community ids
    cols = np.arange(len(act))[None, :]
    L0 = state0.L.reshape(kk, -1)[:, act][top, cols]  # (T, n_a)
    phi_half = 0.5 * phi_act[top, cols]
    phi_sum_half = state0.phi_sum_half.ravel()[act]
    base0 = state0.base.ravel()[act]
    q_act0 = state0.q.ravel()[act]
    tables = _UpdateTables(state0, lookup, calibration, cfg, width=w)
    r_s2 = (cfg.r_s_m * cpm) ** 2
    a_half = 0.5 * calibration.a
    b_half = 0.5 * np.broadcast_to(state0.b, grid.shape).ravel()[act]  # the logit offset per active cell
    var = cfg.sensor_sigma_m**2
    hyps: list[Hypothesis] = []
    fast = cfg.fast_kernel and HAVE_NUMBA and len(act) > 0
    centres = grid.origin + (np.column_stack([ax, ay]) + 0.5) / cpm
    order = draw_order(centres, c, robot_heading, cell_m=1.0 / cpm)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    kmax = cell_community(phi_act, centres, detections.pos, communities.labels)  # Alg. 1, line 23, per cell
    if fast:  # the compiled loop (socialfg.imputation.kernel): same arithmetic, same draws
        needed = np.unique(kmax)
        box_row = np.full(kk, -1, dtype=np.int64)
        box_row[needed] = np.arange(len(needed))
        boxes = [tables.box(int(k)) for k in needed]
        absent_boxes = np.ascontiguousarray(np.stack([b[0] for b in boxes]))
        diff_boxes = np.ascontiguousarray(np.stack([b[1] for b in boxes]))
        claim_mode = 1 if tables.subtract else (2 if tables.claim is not None else 0)
        claim = tables.claim if tables.claim is not None else np.zeros(1)
        top64 = np.ascontiguousarray(top, dtype=np.int64)
    for hi, g in enumerate(rng.spawn(cfg.hypotheses)):  # Alg. 1, line 18
        if fast:
            js, ks, err = sample_hypothesis(
                g.random(cfg.max_virtual), order, rank, in_nav, ay, ax, L0, top64, phi_half, phi_sum_half,
                base0, q_act0, b_half, a_half, kmax, box_row, absent_boxes, diff_boxes, tables.exclusion, claim,
                claim_mode, tables.m, tables.mx, r_s2, cfg.eps_s, cfg.max_virtual, cfg.tie_evidence, TIE_Q,
                cfg.draw_min_q)
            chosen = list(zip(ay[js].tolist(), ax[js].tolist(), ks.tolist()))
        else:
            chosen, err = _sample_numpy(g, order, rank, in_nav, ay, ax, L0, top, phi_half, phi_sum_half, base0,
                                        q_act0, b_half, a_half, kmax, tables, r_s2, cfg)
        v = len(chosen)
        idx = np.array(chosen, dtype=np.int64).reshape(v, 3)
        pos = grid.origin + (idx[:, [1, 0]] + 0.5) / grid.cells_per_m
        hyps.append(Hypothesis(
            h=hi, pos=pos, vel=state0.velocity[idx[:, 2]].reshape(v, 2), community=idx[:, 2],
            cov=np.broadcast_to(var * np.eye(2), (v, 2, 2)).copy(), error=float(err)))
        logger.debug("hypothesis %d: %d virtual agents, error %.3f", hi, v, err)
    return q0, hyps  # Alg. 1, line 27


TIE_Q = 1e-12  # q values this close are a tie for the local maximum (both frames' rounding agree)


def draw_order(centres: NDArray, robot_pos: NDArray, robot_heading: float, *, cell_m: float) -> NDArray:
    """(N,) int64: the order in which Alg. 1 line 21 accumulates q over the cells, fixed in the robot frame.

    Choice (the paper is silent; any order gives the same distribution): by distance from the
    robot, then by bearing counter-clockwise from its heading. Keys are quantised (1e-6 of a cell
    squared, 1e-6 rad) so that the rounding of two frames of one scene cannot swap two cells; the
    bearing key wraps, so a cell dead ahead is first whether its bearing rounds to 0 or to 2 pi.
    Under a rotation of the whole scene by a quarter turn (the grid maps onto itself) or any
    translation, the same cells come in the same order, hence the same seed draws the same cells.

    Args:
        centres: (N, 2) metres, the cells' centres; robot_pos: (2,); robot_heading: radians;
        cell_m: the cell size (the unit of the distance key).
    """
    d = np.asarray(centres, dtype=np.float64) - np.asarray(robot_pos, dtype=np.float64).reshape(1, 2)
    dist_key = np.rint(((d[:, 0] ** 2 + d[:, 1] ** 2) / cell_m**2) * 1e6).astype(np.int64)
    full_turn = int(round(2 * math.pi * 1e6))
    bearing = np.arctan2(d[:, 1], d[:, 0]) - robot_heading
    bearing_key = np.rint(np.mod(bearing, 2 * math.pi) * 1e6).astype(np.int64) % full_turn
    return np.lexsort((bearing_key, dist_key)).astype(np.int64)


def local_maximum(q: NDArray, near: NDArray, rank: NDArray) -> int:
    """Alg. 1 line 21's move to the local maximum: the cell of ``near`` with the largest q, a tie
    (within ``TIE_Q``) going to the lowest ``rank`` (the draw order), not to the grid's row order."""
    qn = q[near]
    cand = near[qn >= qn.max() - TIE_Q]
    return int(cand[np.argmin(rank[cand])])


def cell_community(phi: NDArray, centres: NDArray, pos: NDArray, labels: NDArray) -> NDArray:
    r"""The community a virtual agent at each cell joins, Alg. 1 line 23: :math:`\arg\max_k \phi_k(x)`.

    Choice (the paper is silent on ties): :math:`\phi` is a soft kNN vote, so ties are common (three
    voters of three communities give 1/3 each). A tie goes to the community of the nearest
    detection (Euclidean) among the tied communities, not to the lowest label: labels follow the
    order in which detections are listed, and the hypotheses must not (tests/property). An exact
    tie in distance as well falls to the lower label.

    Args:
        phi: (K, N) territories at N cells.
        centres: (N, 2) metres, the cells' centres.
        pos: (M, 2) detections; labels: (M,) their communities (M = 0: the pseudo-community 0).
    Returns:
        (N,) int64 community per cell.
    """
    kmax = np.argmax(phi, axis=0).astype(np.int64) if len(phi) else np.zeros(phi.shape[1], np.int64)
    if len(phi) < 2 or len(pos) == 0 or phi.shape[1] == 0:
        return kmax
    best = phi.max(axis=0)
    tied = np.flatnonzero((phi == best).sum(axis=0) > 1)
    if len(tied) == 0:
        return kmax
    labels = np.asarray(labels, dtype=np.int64)
    for chunk in np.array_split(tied, max(1, len(tied) * len(pos) // 4_000_000 + 1)):  # bounded memory
        d2 = ((centres[chunk, None, :] - pos[None, :, :]) ** 2).sum(axis=-1)  # (n, M)
        eligible = phi[labels[None, :], chunk[:, None]] == best[chunk, None]
        d2[~eligible] = np.inf
        kmax[chunk] = labels[np.argmin(d2, axis=1)]
    return kmax


def _sample_numpy(g: np.random.Generator, order, rank, in_nav, ay, ax, L0, top, phi_half, phi_sum_half, base0,
                  q_act0, b_half, a_half, kmax, tables: "_UpdateTables", r_s2: float, cfg: ImputationConfig):
    """One hypothesis of Alg. 1 (lines 19-24) in numpy on the active cells: the reference loop that
    :func:`socialfg.imputation.kernel.sample_hypothesis` is held to. Returns (chosen (iy, ix, k),
    error)."""
    # Alg. 1, line 19: Z^{+(h)} <- Z (a fresh copy of the detections' maps).
    L = L0.copy()
    base = base0.copy()
    q = q_act0.copy()
    claimed = np.zeros(len(q_act0)) if tables.subtract else None
    chosen: list[tuple[int, int, int]] = []
    err = 0.0
    while len(chosen) < cfg.max_virtual and len(q_act0):
        drawable = in_nav if cfg.draw_min_q <= 0.0 else in_nav & (q > cfg.draw_min_q)
        qn = np.where(drawable, q, 0.0)
        if not qn.max() > cfg.eps_s:  # Alg. 1, line 20
            break
        # Alg. 1, line 21: draw x ~ q on the r_nav disk, then the local maximum of q within r_s.
        cs = np.cumsum(qn[order])
        j = int(order[min(int(np.searchsorted(cs, g.random() * cs[-1], side="right")), len(q_act0) - 1)])
        d2 = (ay - ay[j]) ** 2 + (ax - ax[j]) ** 2
        j = local_maximum(q, np.flatnonzero(d2 <= r_s2), rank)
        iy, ix = int(ay[j]), int(ax[j])
        err -= math.log(max(q[j], 1e-300))
        # Alg. 1, lines 22-23: add x_s to Z^{+(h)}, community argmax_k phi_k(x_s).
        k = int(kmax[j])
        chosen.append((iy, ix, k))
        # Alg. 1, line 24: update q (lines 6-17), only on the active cells the agent reaches.
        # Active cells are sorted by row, so rows iy-m..iy+m are one contiguous slice (views,
        # no fancy indexing); the tables are zero outside the agent's square.
        m = tables.m
        sl = slice(int(np.searchsorted(ay, iy - m)), int(np.searchsorted(ay, iy + m, side="right")))
        off = tables.offsets(ay[sl] - iy, ax[sl] - ix)
        absent, diff = tables.box(k)
        Lv = L[:, sl]
        if cfg.tie_evidence:
            Lv += absent.take(off)
            Lv += (top[:, sl] == k) * diff.take(off)
        bv = base[sl]
        bv[tables.exclusion.take(off)] = 0.0  # body exclusion
        if claimed is not None:
            claimed[sl] += tables.claim.take(off)
        elif tables.claim is not None:
            bv *= 1.0 - min(float(q[j]), 1.0) * tables.claim.take(off)
        t = np.tanh(a_half * Lv + b_half[sl])
        t *= phi_half[:, sl]
        qv = q[sl]
        np.sum(t, axis=0, out=qv)
        qv += phi_sum_half[sl]
        qv *= bv
        if claimed is not None:
            qv -= np.minimum(claimed[sl], 1.0)
            np.maximum(qv, 0.0, out=qv)
    return chosen, err
