"""Smooth the tracks over the window, then re-optimise each hypothesis (method ``fg``).

:func:`refine_frame` runs graph 1 of :mod:`socialfg.graph.build` once (the tracked people over the
last ~1 s, with their ties), then graph 2 per hypothesis (its virtual agents with ties to the
smoothed tracks and the occlusion factor), both with the Python-driven Levenberg-Marquardt of
:mod:`socialfg.graph.solve`. Each refined hypothesis carries the marginal covariances of its
virtual agents and its final graph error; hypotheses are returned ranked by that error.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from socialfg.config import GraphConfig
from socialfg.errors import ConvergenceError
from socialfg.factors import OcclusionSurface
from socialfg.graph.build import TieSurfaces, track_window_graph, virtual_graph
from socialfg.graph.keys import v_key, x_key
from socialfg.graph.solve import levenberg_marquardt, marginal_covariances
from socialfg.types import BlindSpotGrid, Detections, Hypothesis


@dataclass
class RefinedFrame:
    """Smoothed tracks at the current slot and the refined, ranked hypotheses.

    Attributes:
        agent_pos, agent_vel: (M, 2) smoothed current positions (m) and velocities (m/s), in the
            order of the current believed agents.
        hypotheses: refined hypotheses, lowest graph error first (``h`` keeps the sampling index).
        window_error: the window graph's final error.
    """

    agent_pos: NDArray
    agent_vel: NDArray
    hypotheses: list[Hypothesis]
    window_error: float


def refine_frame(history: Sequence[Detections], strong: NDArray, labels: NDArray, hyps: Sequence[Hypothesis],
                 surfaces: TieSurfaces, blind: BlindSpotGrid, *, cfg: GraphConfig, r_max_m: float,
                 n_neighbours: int = 3, occlusion_sigma_m: float = 0.1,
                 covariances: bool = True, walkable: NDArray | None = None) -> RefinedFrame:
    """Graph 1 once, then graph 2 per hypothesis (module docstring).

    Args:
        history: believed agents per window slot, oldest first (the last is now).
        strong: (M, M) bool tie classes of the current agents.
        labels: (M,) int64 their communities.
        hyps: Algorithm 1's hypotheses.
        surfaces: tie cost surfaces of the learned tie model.
        blind: the current blind-spot grid (occlusion factor).
        cfg: graph settings.
        r_max_m: tie radius.
        n_neighbours: tie factors per agent.
        occlusion_sigma_m: occlusion factor sigma.
        covariances: compute the virtual agents' marginal covariances.
        walkable: (H, W) bool walkable prior on ``blind``'s grid: the occlusion factor then pulls
            virtual agents into unseen *walkable* cells (:class:`~socialfg.factors.OcclusionSurface`).
    Returns:
        the refined frame.
    """
    now = history[-1]
    kk = len(history) - 1
    if len(now) and cfg.smooth_tracks:
        g1, v1 = track_window_graph(history, strong, surfaces, cfg=cfg, n_neighbours=n_neighbours, r_max_m=r_max_m)
        res1 = levenberg_marquardt(g1, v1, cfg=cfg)
        ids = now.track_id.tolist()
        pos = np.array([res1.values.atPoint2(x_key(a, kk)) for a in ids]).reshape(-1, 2)
        vel = np.array([res1.values.atPoint2(v_key(a, kk)) for a in ids]).reshape(-1, 2)
        werr = float(res1.error)
    else:
        pos, vel, werr = np.array(now.pos).reshape(-1, 2), np.array(now.vel).reshape(-1, 2), 0.0
    occ = OcclusionSurface(blind, walkable=walkable)
    out: list[Hypothesis] = []
    for h in hyps:
        if len(h) == 0:
            out.append(replace(h, error=0.0))
            continue
        g2, v2, ukeys = virtual_graph(now.track_id, pos, vel, labels, h.pos, h.community, surfaces, occ,
                                      n_neighbours=n_neighbours, r_max_m=r_max_m,
                                      occlusion_sigma_m=occlusion_sigma_m, slot=kk)
        res2 = levenberg_marquardt(g2, v2, cfg=cfg)
        upos = np.array([res2.values.atPoint2(k) for k in ukeys]).reshape(-1, 2)
        cov = h.cov
        if covariances:
            try:
                cm = marginal_covariances(g2, res2.values, ukeys)
                cov = np.stack([cm[k] for k in ukeys])
            except ConvergenceError:
                pass  # keep Alg. 1's sensor covariance: the graph was singular at the optimum
        out.append(Hypothesis(h.h, upos, h.vel, h.community, cov, float(res2.error)))
    out.sort(key=lambda x: x.error)
    return RefinedFrame(pos, vel, out, werr)
