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
from socialfg.factors import OcclusionSurface, TieSurface, make_occlusion_factor, make_tie_factor
from socialfg.graph.keys import u_key, v_key, x_key
from socialfg.graph.noise import detection_noise, motion_psd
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


def track_window_graph(history: Sequence[Detections], strong: NDArray, surfaces: TieSurfaces, *,
                       cfg: GraphConfig, n_neighbours: int, r_max_m: float,
                       tie_sigma: float = 1.0) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The sliding-window graph of the tracked people (module docstring, graph 1).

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
        the graph and its initial values (the track estimates).
    """
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    det_noise = detection_noise(cfg)
    vel_noise = gtsam.noiseModel.Isotropic.Sigma(2, VELOCITY_PRIOR_SIGMA_MPS)
    psd = motion_psd(cfg)
    last: dict[int, tuple[int, float]] = {}
    for k, det in enumerate(history):
        for a, p, v in zip(det.track_id.tolist(), det.pos, det.vel):
            xk, vk = x_key(a, k), v_key(a, k)
            values.insert(xk, gtsam.Point2(*p))
            values.insert(vk, gtsam.Point2(*v))
            graph.add(gtsam.PriorFactorPoint2(xk, gtsam.Point2(*p), det_noise))
            graph.add(gtsam.PriorFactorPoint2(vk, gtsam.Point2(*v), vel_noise))
            prev = last.get(a)
            if prev is not None and prev[0] == k - 1 and det.t > prev[1]:
                graph.add(gtsam.WnoaMotionFactorPoint2(gtsam.StateData(x_key(a, k - 1), v_key(a, k - 1), prev[1]),
                                                       gtsam.StateData(xk, vk, det.t), psd))
            last[a] = (k, det.t)
    now = history[-1]
    kk = len(history) - 1
    ids = now.track_id.tolist()
    for i, nb in enumerate(nearest_neighbours(now.pos, now.pos, k=n_neighbours, r_max_m=r_max_m, exclude_self=True)):
        for j in nb.tolist():
            graph.add(make_tie_factor(surfaces.of(bool(strong[i, j])), x_key(ids[i], kk), v_key(ids[i], kk),
                                      x_key(ids[j], kk), sigma=tie_sigma))
    return graph, values


def virtual_graph(agent_id: NDArray, agent_pos: NDArray, agent_vel: NDArray, agent_label: NDArray,
                  virtual_pos: NDArray, virtual_comm: NDArray, surfaces: TieSurfaces,
                  occlusion: OcclusionSurface | None, *, n_neighbours: int, r_max_m: float,
                  occlusion_sigma_m: float, tie_sigma: float = 1.0, slot: int = 0
                  ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values, list[int]]:
    """One hypothesis' graph (module docstring, graph 2).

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
        graph, initial values, and the virtual agents' keys.
    """
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    fixed = gtsam.noiseModel.Isotropic.Sigma(2, FIXED_SIGMA)
    prior = gtsam.noiseModel.Isotropic.Sigma(2, VIRTUAL_PRIOR_SIGMA_M)
    used: set[int] = set()
    ukeys = []
    nbs = nearest_neighbours(agent_pos, virtual_pos, k=n_neighbours, r_max_m=r_max_m, exclude_self=False)
    for v, (p, c, nb) in enumerate(zip(virtual_pos, virtual_comm.tolist(), nbs)):
        uk = u_key(v, slot)
        ukeys.append(uk)
        values.insert(uk, gtsam.Point2(*p))
        graph.add(gtsam.PriorFactorPoint2(uk, gtsam.Point2(*p), prior))
        if occlusion is not None:
            graph.add(make_occlusion_factor(occlusion, uk, sigma_m=occlusion_sigma_m))
        for i in nb.tolist():
            a = int(agent_id[i])
            if i not in used:
                used.add(i)
                values.insert(x_key(a, slot), gtsam.Point2(*agent_pos[i]))
                values.insert(v_key(a, slot), gtsam.Point2(*agent_vel[i]))
                graph.add(gtsam.PriorFactorPoint2(x_key(a, slot), gtsam.Point2(*agent_pos[i]), fixed))
                graph.add(gtsam.PriorFactorPoint2(v_key(a, slot), gtsam.Point2(*agent_vel[i]), fixed))
            graph.add(make_tie_factor(surfaces.of(int(agent_label[i]) == c), x_key(a, slot), v_key(a, slot), uk,
                                      sigma=tie_sigma))
    return graph, values, ukeys
