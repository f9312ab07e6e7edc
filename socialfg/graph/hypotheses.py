"""Smooth the tracks over the window, then re-optimise each hypothesis (method ``fg``).

:func:`refine_frame` runs graph 1 of :mod:`socialfg.graph.build` once (the tracked people over the
last ~1 s, with their ties), then graph 2 per hypothesis (its virtual agents with ties to the
smoothed tracks and the occlusion factor), both as :class:`~socialfg.graph.problem.Problem` s solved on the configured path
(:func:`~socialfg.graph.batched.solve_problem`: numpy-batched by default, GTSAM as the reference). Each refined hypothesis carries the marginal covariances of its
virtual agents and its final graph error; hypotheses are returned ranked by that error.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from socialfg.config import GraphConfig
from socialfg.factors import OcclusionSurface
from socialfg.graph.batched import marginals_of, solve_many, solve_problem
from socialfg.graph.build import TieSurfaces, track_window_problem, virtual_problem
from socialfg.graph.keys import v_key, x_key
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
        p1 = track_window_problem(history, strong, surfaces, cfg=cfg, n_neighbours=n_neighbours, r_max_m=r_max_m)
        res1 = solve_problem(p1, cfg=cfg)
        index = {int(k): i for i, k in enumerate(p1.keys.tolist())}
        ids = now.track_id.tolist()
        pos = res1.x[[index[x_key(a, kk)] for a in ids]].reshape(-1, 2)
        vel = res1.x[[index[v_key(a, kk)] for a in ids]].reshape(-1, 2)
        werr = float(res1.error)
    else:
        pos, vel, werr = np.array(now.pos).reshape(-1, 2), np.array(now.vel).reshape(-1, 2), 0.0
    occ = OcclusionSurface(blind, walkable=walkable)
    todo = [h for h in hyps if len(h)]
    built = [virtual_problem(now.track_id, pos, vel, labels, h.pos, h.community, surfaces, occ,
                             n_neighbours=n_neighbours, r_max_m=r_max_m, occlusion_sigma_m=occlusion_sigma_m, slot=kk)
             for h in todo]
    problems, uvars = [b[0] for b in built], [b[1] for b in built]
    results = solve_many(problems, cfg=cfg)  # the H graphs in lockstep on the batched path
    covs = marginals_of(problems, results, uvars, cfg=cfg) if covariances else [None] * len(todo)
    refined = {}
    for h, res, uvar, cov in zip(todo, results, uvars, covs):
        # a singular graph at the optimum keeps Alg. 1's sensor covariance
        refined[id(h)] = Hypothesis(h.h, res.x[uvar].reshape(-1, 2), h.vel, h.community, h.cov if cov is None else cov,
                                    float(res.error))
    out = [refined.get(id(h), replace(h, error=0.0)) for h in hyps]
    out.sort(key=lambda x: x.error)
    return RefinedFrame(pos, vel, out, werr)
