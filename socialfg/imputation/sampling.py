r"""Sampling imputed crowds, paper §Sampling an Imputed Crowd and Alg. 1 (alg:crowd-pred-init).

For each hypothesis h the virtual agents are drawn one at a time from q (restricted to the
``r_nav`` disk around the robot), moved to the local maximum of q within ``r_s``, given the
community :math:`\arg\max_k \phi_k(x_s)` and its velocity, and q is updated, until
:math:`\max q \le \epsilon_s` within ``r_nav`` of the robot.
"""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray

from socialfg.config import ImputationConfig
from socialfg.errors import ShapeError
from socialfg.imputation.occupancy import build_state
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


def impute(detections: Detections, communities: Communities, blind: BlindSpotGrid, lookup: TieLookup,
           calibration: Calibration, *, robot_pos: NDArray, cfg: ImputationConfig,
           walkable: NDArray | None = None, rng: np.random.Generator
           ) -> tuple[OccupancyGrid, list[Hypothesis]]:
    r"""Occlusion-aware crowd imputation, paper Alg. 1: q once, then H sampled crowds.

    Choices where the paper is silent:

    * draws are restricted to cells within ``cfg.r_nav_m`` of the robot, with probability
      proportional to q (cumulative sum over that disk); the local-maximum search (radius
      ``cfg.r_s_m``) may leave the disk;
    * at most ``cfg.max_virtual`` virtual agents per hypothesis;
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
        cfg: ``eps_s``, ``r_s_m``, ``r_nav_m``, ``hypotheses``, ``max_virtual``,
            ``sensor_sigma_m``, ``min_separation_m``, ``use_walkable``.
        walkable: (H, W) bool or None.
        rng: random generator (its children seed the hypotheses).
    Returns:
        q before any virtual agent (the occupancy map of the detections), and ``cfg.hypotheses``
        hypotheses.
    Raises:
        ShapeError: inputs that do not match (see ``occupancy_map``).
    """
    robot_pos = np.asarray(robot_pos, dtype=np.float64).reshape(-1)
    if robot_pos.shape != (2,):
        raise ShapeError(f"impute: robot_pos must have shape (2,), found {robot_pos.shape}")
    grid = blind.grid
    h, w = grid.shape
    # Alg. 1, lines 1-4 (ties, communities, territories, velocities) are the caller's inputs.
    # Alg. 1, lines 5-17: q for the detections alone.
    state0 = build_state(detections, communities, blind, lookup, calibration, cfg=cfg, walkable=walkable)
    q0 = OccupancyGrid(grid, state0.q.copy())

    nav = disk_cells(grid, robot_pos, cfg.r_nav_m)
    rs_off = _disk_offsets(cfg.r_s_m * grid.cells_per_m)
    # The loop only reads q within r_nav + r_s of the robot: keep q up to date there only.
    iy_r, ix_r, _ = grid.to_index(robot_pos[None])
    reach = int(math.ceil((cfg.r_nav_m + cfg.r_s_m) * grid.cells_per_m)) + 1
    a0, a1, b0, b1 = state0.active
    state0.active = (max(a0, int(iy_r[0]) - reach), min(a1, int(iy_r[0]) + reach + 1),
                     max(b0, int(ix_r[0]) - reach), min(b1, int(ix_r[0]) + reach + 1))
    var = cfg.sensor_sigma_m**2
    hyps: list[Hypothesis] = []
    for hi, g in enumerate(rng.spawn(cfg.hypotheses)):  # Alg. 1, line 18
        st = state0.copy()  # Alg. 1, line 19: Z^{+(h)} <- Z
        qf = st.q.ravel()
        chosen: list[tuple[int, int, int]] = []
        err = 0.0
        while len(chosen) < cfg.max_virtual and len(nav):
            qn = qf[nav]
            if not qn.max() > cfg.eps_s:  # Alg. 1, line 20
                break
            # Alg. 1, line 21: draw x ~ q on the r_nav disk, then the local maximum of q within r_s.
            cs = np.cumsum(qn)
            j = min(int(np.searchsorted(cs, g.random() * cs[-1], side="right")), len(nav) - 1)
            iy, ix = divmod(int(nav[j]), w)
            ry = iy + rs_off[:, 0]
            rx = ix + rs_off[:, 1]
            ok = (ry >= 0) & (ry < h) & (rx >= 0) & (rx < w)
            cand = ry[ok] * w + rx[ok]
            best = int(cand[np.argmax(qf[cand])])
            iy, ix = divmod(best, w)
            err -= math.log(max(qf[best], 1e-300))
            # Alg. 1, lines 22-23: add x_s to Z^{+(h)}, community argmax_k phi_k(x_s).
            k = int(np.argmax(st.phi[:, iy, ix]))
            chosen.append((iy, ix, k))
            # Alg. 1, line 24: update q (lines 6-17), incrementally around x_s.
            st.add_agent(iy, ix, k, claim=float(qf[best]) if cfg.claim else 0.0)
        v = len(chosen)
        idx = np.array(chosen, dtype=np.int64).reshape(v, 3)
        pos = grid.origin + (idx[:, [1, 0]] + 0.5) / grid.cells_per_m
        hyps.append(Hypothesis(
            h=hi, pos=pos, vel=st.velocity[idx[:, 2]].reshape(v, 2), community=idx[:, 2],
            cov=np.broadcast_to(var * np.eye(2), (v, 2, 2)).copy(), error=float(err)))
        logger.debug("hypothesis %d: %d virtual agents, error %.3f", hi, v, err)
    return q0, hyps  # Alg. 1, line 27
