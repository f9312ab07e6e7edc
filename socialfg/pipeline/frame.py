"""The robot side at one perceived scan: communities, q(x), Algorithm 1, and the graph refinement.

Both the evaluation of simulated robots and the smoothing of recorded bags call these functions
on a :class:`~socialfg.pipeline.robot.PerceivedFrame` (or anything with its fields); none of them
reads ground truth.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from socialfg.config import Config
from socialfg.imputation import impute, q_support, walkable_on_grid
from socialfg.pipeline.robot import PerceivedFrame
from socialfg.ties import build_communities
from socialfg.ties.lookup import TieLookup
from socialfg.types import SocialModel


def tie_lookup(ties, cfg: Config) -> TieLookup:
    """The imputation's cached tie rasters at the grid resolution and sensor model of ``cfg``."""
    return TieLookup(ties, cells_per_m=cfg.sensing.cells_per_m, sensor_sigma_m=cfg.imputation.sensor_sigma_m)


def impute_frame(obs: PerceivedFrame, model: SocialModel, lookup: TieLookup, *, cfg: Config,
                 rng: np.random.Generator, gate: bool | None = None, walkable=None,
                 timing: dict[str, float] | None = None):
    """Alg. 1 lines 2-4 and the sampling at one frame: communities, territories, q and H hypotheses.

    The imputation gate (``cfg.imputation.gate``, or ``gate`` if given) closed at this frame gives
    H empty hypotheses (the detections alone). ``walkable``: the model's walkable prior already
    read on ``obs.blind.grid`` (:func:`walkable_mask`; None: read here). ``timing``, if given,
    receives the ms of ``communities`` and of ``imputation`` (the walkable read included).

    Returns:
        (communities (territories on :func:`~socialfg.imputation.q_support`'s cells only, 0
        elsewhere), occupancy q before any virtual agent, hypotheses).
    """
    det = obs.detections
    t0 = time.perf_counter()
    wmask = walkable if walkable is not None else walkable_mask(model, obs)
    t1 = time.perf_counter()
    # territories only where q can be above 0: the imputation reads them nowhere else
    comm = build_communities(det.pos, det.vel, obs.strong, obs.blind.grid, cfg=cfg.communities,
                             cells=q_support(obs.blind, wmask, cfg.imputation))
    t2 = time.perf_counter()
    occ, hyps = impute(det, comm, obs.blind, lookup, model.calibration, robot_pos=obs.robot_pos,
                       robot_heading=obs.robot_heading, cfg=cfg.imputation, walkable=wmask, rng=rng, gate=gate)
    if timing is not None:
        timing["communities"] = 1e3 * (t2 - t1)
        timing["imputation"] = 1e3 * (t1 - t0 + time.perf_counter() - t2)
    return comm, occ, hyps


def walkable_mask(model: SocialModel, obs: PerceivedFrame):
    """(H, W) bool: the model's walkable prior on the frame's grid, or None without one."""
    return walkable_on_grid(model.walkable, obs.blind.grid) if model.walkable is not None else None


def with_belief(obs: PerceivedFrame, tracker: str) -> PerceivedFrame:
    """The frame as seen through an extra tracker's tracks (``obs.beliefs[tracker]``); ``obs`` itself
    when that tracker did not run (the oracle detector has no tracker)."""
    b = obs.beliefs.get(tracker)
    if b is None:
        return obs
    return replace(obs, detections=b.detections, history=b.history, tie=b.tie, strong=b.strong)


def fg_frame(obs: PerceivedFrame, model: SocialModel, lookup: TieLookup, surfaces, *, cfg: Config,
             rng: np.random.Generator, covariances: bool = False, tracker: str = "fg", walkable=None):
    """Method ``fg`` (or ``fg_offline``, ``tracker="fg_offline"``) at one frame: that tracker's
    tracks (``obs.beliefs[tracker]``; the oracle's detections when no tracker ran), Alg. 1 on them,
    each hypothesis refined in its graph (``graph.refine``; else Alg. 1's samples as they are).
    ``walkable``: the model's walkable prior already read on ``obs.blind.grid`` (None: read here).
    q is the model's calibration for ``tracker`` when it has one (``SocialModel.for_tracker``).

    Returns:
        (the refined frame, the occupancy q before any virtual agent, timings in ms:
        ``fg_imputation`` and ``graph``).
    """
    from socialfg.graph.hypotheses import RefinedFrame, refine_frame

    t0 = time.perf_counter()
    model = model.for_tracker(tracker)
    fobs = with_belief(obs, tracker)
    wmask = walkable_mask(model, obs) if walkable is None else walkable
    comm, occ, hyps = impute_frame(fobs, model, lookup, cfg=cfg, rng=rng, walkable=wmask)
    t1 = time.perf_counter()
    if cfg.graph.refine:
        ref = refine_frame(fobs.history, fobs.strong, comm.labels, hyps, surfaces, obs.blind, cfg=cfg.graph,
                           r_max_m=cfg.ties.r_max_m, covariances=covariances,
                           walkable=wmask if cfg.graph.refine_walkable else None)
    else:
        ref = RefinedFrame(fobs.detections.pos, fobs.detections.vel, list(hyps), 0.0)
    return ref, occ, {"fg_imputation": 1e3 * (t1 - t0), "graph": 1e3 * (time.perf_counter() - t1)}
