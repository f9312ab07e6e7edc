"""Factor graphs of the tracker-imputer (paper Fig. multi-social-object-tracking, made real in GTSAM).

Two graphs, built from plain arrays:

1. :func:`track_window_graph`: the tracked people over the sliding window (about 1 s): per agent
   and slot a position ``x_key(a, k)`` and a velocity ``v_key(a, k)``, robust position priors
   from the robot's track estimates, ``WnoaMotionFactorPoint2`` between consecutive slots, a weak
   velocity prior (so a one-slot agent has a defined heading), and at the current slot the social
   tie factors between each agent and its nearest neighbours (strong or absent, from the tie
   classes). Built-in factors everywhere except the ties.
2. :func:`virtual_graph`: one hypothesis' virtual agents ``u_key(v, K)`` at the current slot with
   tie factors from their nearest tracked neighbours, the occlusion factor (stay in blind spots)
   and a weak prior at the sampled position; the tracked agents enter with tight priors at their
   smoothed estimate.

Choice: hypotheses are re-optimised with the tracks held at their smoothed estimate (graph 2),
not jointly with the whole window: the window is shared by the H hypotheses, so it is solved
once per frame, and each hypothesis costs a graph of a few dozen variables.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np
from numpy.typing import NDArray

from socialfg.config import GraphConfig
from socialfg.factors import OcclusionSurface, TieSurface
from socialfg.graph.keys import u_key, v_key, x_key
from socialfg.graph.problem import OcclusionFactors, Point2Priors, Problem, TieFactors, Variables, WnoaMotions
from socialfg.types import Detections, TieModel

VELOCITY_PRIOR_SIGMA_MPS = 0.5  # weak prior on each slot's velocity from the tracker
VIRTUAL_PRIOR_SIGMA_M = 0.5  # a virtual agent stays near where Alg. 1 sampled it
FIXED_SIGMA = 1e-3  # tracked agents held at their smoothed estimate in the hypothesis graphs


@dataclass
class TieSurfaces:
    """The strong and absent tie factors' cost surfaces of one tie model (built once per model)."""

    strong: TieSurface
    absent: TieSurface

    @staticmethod
    def from_model(model: TieModel) -> "TieSurfaces":
        """Both cost surfaces of a learned tie model."""
        return TieSurfaces(TieSurface(model, "strong"), TieSurface(model, "absent"))

    def of(self, is_strong: bool) -> TieSurface:
        return self.strong if is_strong else self.absent


def nearest_neighbours(pos: NDArray, query: NDArray, *, k: int, r_max_m: float,
                       exclude_self: bool) -> list[NDArray]:
    """For each query point, the indices of its ``k`` nearest ``pos`` rows within ``r_max_m``."""
    if len(pos) == 0:
        return [np.zeros(0, np.int64) for _ in range(len(query))]
    d = np.linalg.norm(query[:, None, :] - pos[None, :, :], axis=-1)
    if exclude_self:
        np.fill_diagonal(d, np.inf)
    order = np.argsort(d, axis=1)[:, :k]
    return [o[d[i, o] <= r_max_m] for i, o in enumerate(order)]


def _tie_sets(xi: NDArray, vi: NDArray, xj: NDArray, is_strong: NDArray, surfaces: TieSurfaces,
              sigma: float) -> list[TieFactors]:
    """Tie factors split by kind (one set per cost surface)."""
    out = []
    for kind in (True, False):
        sel = np.asarray(is_strong, dtype=bool) == kind
        if sel.any():
            out.append(TieFactors(np.asarray(xi)[sel], np.asarray(vi)[sel], np.asarray(xj)[sel], surfaces.of(kind), sigma))
    return out


def track_window_problem(history: Sequence[Detections], strong: NDArray, surfaces: TieSurfaces, *,
                         cfg: GraphConfig, n_neighbours: int, r_max_m: float, tie_sigma: float = 1.0) -> Problem:
    """The sliding-window graph of the tracked people (module docstring, graph 1), as arrays.

    Args:
        history: the robot's believed agents per slot, oldest first; the last is the current slot.
            Agents are identified by ``track_id`` (>= 0).
        strong: (M, M) bool tie classes of the current agents (order of ``history[-1]``).
        surfaces: tie cost surfaces.
        cfg: graph settings (detection noise, WNOA density).
        n_neighbours: tie factors per agent (its nearest neighbours within ``r_max_m``).
        r_max_m: the tie radius.
        tie_sigma: temperature of the tie factors.
    Returns:
        the :class:`~socialfg.graph.problem.Problem`; its initial values are the track estimates.
    """
    reg = Variables()
    xs, vs, ps, vels = [], [], [], []
    x1, v1, x2, v2, t1, t2 = [], [], [], [], [], []
    last: dict[int, tuple[int, float, int, int]] = {}
    for k, det in enumerate(history):
        for a, p, v in zip(det.track_id.tolist(), det.pos, det.vel):
            xi, vi = reg.add(x_key(a, k), p), reg.add(v_key(a, k), v)
            xs.append(xi), vs.append(vi), ps.append(p), vels.append(v)
            prev = last.get(a)
            if prev is not None and prev[0] == k - 1 and det.t > prev[1]:
                x1.append(prev[2]), v1.append(prev[3]), x2.append(xi), v2.append(vi), t1.append(prev[1]), t2.append(det.t)
            last[a] = (k, det.t, xi, vi)
    i64 = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    factors = [Point2Priors(i64(xs), np.asarray(ps, dtype=np.float64).reshape(-1, 2), cfg.detection_sigma_m,
                            cfg.robust, cfg.robust_k),
               Point2Priors(i64(vs), np.asarray(vels, dtype=np.float64).reshape(-1, 2), VELOCITY_PRIOR_SIGMA_MPS)]
    if x1:
        factors.append(WnoaMotions(i64(x1), i64(v1), i64(x2), i64(v2), np.array(t1), np.array(t2), cfg.motion_qc))
    now = history[-1]
    kk = len(history) - 1
    ids = now.track_id.tolist()
    ti, tv, tj, ts = [], [], [], []
    for i, nb in enumerate(nearest_neighbours(now.pos, now.pos, k=n_neighbours, r_max_m=r_max_m, exclude_self=True)):
        for j in nb.tolist():
            ti.append(reg.index(x_key(ids[i], kk))), tv.append(reg.index(v_key(ids[i], kk)))
            tj.append(reg.index(x_key(ids[j], kk))), ts.append(bool(strong[i, j]))
    factors += _tie_sets(i64(ti), i64(tv), i64(tj), np.array(ts, dtype=bool), surfaces, tie_sigma)
    return reg.problem(factors)


def track_window_graph(history: Sequence[Detections], strong: NDArray, surfaces: TieSurfaces, *,
                       cfg: GraphConfig, n_neighbours: int, r_max_m: float,
                       tie_sigma: float = 1.0) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """:func:`track_window_problem` as a GTSAM graph and its initial values (the reference path)."""
    return track_window_problem(history, strong, surfaces, cfg=cfg, n_neighbours=n_neighbours, r_max_m=r_max_m,
                                tie_sigma=tie_sigma).to_gtsam()


def virtual_problem(agent_id: NDArray, agent_pos: NDArray, agent_vel: NDArray, agent_label: NDArray,
                    virtual_pos: NDArray, virtual_comm: NDArray, surfaces: TieSurfaces,
                    occlusion: OcclusionSurface | None, *, n_neighbours: int, r_max_m: float,
                    occlusion_sigma_m: float, tie_sigma: float = 1.0, slot: int = 0) -> tuple[Problem, NDArray]:
    """One hypothesis' graph (module docstring, graph 2), as arrays.

    Args:
        agent_id, agent_pos, agent_vel, agent_label: (M,), (M, 2), (M, 2), (M,) the tracked agents at
            the current slot (smoothed) and their communities.
        virtual_pos, virtual_comm: (V, 2), (V,) the hypothesis' virtual agents and communities.
        surfaces: tie cost surfaces; a tie from agent i to a virtual agent is strong when they share
            a community (Alg. 1, lines 11-15), absent otherwise.
        occlusion: the occlusion factor's surface (None: no occlusion factor).
        n_neighbours, r_max_m: tie factors per virtual agent, from its nearest tracked agents.
        occlusion_sigma_m: the occlusion factor's sigma, metres.
        tie_sigma: temperature of the tie factors.
        slot: window slot index used in the keys.
    Returns:
        the problem, and (V,) the virtual agents' variable indices (the first V variables).
    """
    reg = Variables()
    vpos = np.asarray(virtual_pos, dtype=np.float64).reshape(-1, 2)
    uvar = reg.add_many(np.array([u_key(v, slot) for v in range(len(vpos))], dtype=np.int64), vpos)
    nbs = nearest_neighbours(agent_pos, vpos, k=n_neighbours, r_max_m=r_max_m, exclude_self=False)
    used = sorted({i for nb in nbs for i in nb.tolist()})
    ax = {i: reg.add(x_key(int(agent_id[i]), slot), agent_pos[i]) for i in used}
    av = {i: reg.add(v_key(int(agent_id[i]), slot), agent_vel[i]) for i in used}
    ti, tv, tj, ts = [], [], [], []
    for v, (c, nb) in enumerate(zip(np.asarray(virtual_comm).tolist(), nbs)):
        for i in nb.tolist():
            ti.append(ax[i]), tv.append(av[i]), tj.append(uvar[v]), ts.append(int(agent_label[i]) == c)
    i64 = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    fixed_var = i64([ax[i] for i in used] + [av[i] for i in used])
    fixed_mean = np.concatenate([np.asarray(agent_pos, dtype=np.float64).reshape(-1, 2)[used],
                                 np.asarray(agent_vel, dtype=np.float64).reshape(-1, 2)[used]])
    factors = [Point2Priors(uvar, vpos, VIRTUAL_PRIOR_SIGMA_M)]
    if occlusion is not None:
        factors.append(OcclusionFactors(uvar, occlusion, occlusion_sigma_m))
    factors.append(Point2Priors(fixed_var, fixed_mean.reshape(-1, 2), FIXED_SIGMA))
    factors += _tie_sets(i64(ti), i64(tv), i64(tj), np.array(ts, dtype=bool), surfaces, tie_sigma)
    return reg.problem(factors), uvar


def virtual_graph(agent_id: NDArray, agent_pos: NDArray, agent_vel: NDArray, agent_label: NDArray,
                  virtual_pos: NDArray, virtual_comm: NDArray, surfaces: TieSurfaces,
                  occlusion: OcclusionSurface | None, *, n_neighbours: int, r_max_m: float,
                  occlusion_sigma_m: float, tie_sigma: float = 1.0, slot: int = 0
                  ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values, list[int]]:
    """:func:`virtual_problem` as a GTSAM graph (the reference path): graph, initial values, and
    the virtual agents' keys."""
    problem, uvar = virtual_problem(agent_id, agent_pos, agent_vel, agent_label, virtual_pos, virtual_comm,
                                    surfaces, occlusion, n_neighbours=n_neighbours, r_max_m=r_max_m,
                                    occlusion_sigma_m=occlusion_sigma_m, tie_sigma=tie_sigma, slot=slot)
    graph, values = problem.to_gtsam()
    return graph, values, [int(k) for k in problem.keys[uvar]]
