r"""Offline smoothing with hindsight (method ``fg_offline``): a whole recording's tracks, both directions.

The online :class:`~socialfg.graph.tracker.GraphTracker` knows only the past second. Offline, a
person who disappears behind others at :math:`t` and re-appears at :math:`t + 2` s is known to
have been somewhere in between. :class:`OfflineSmoother` uses the whole recording in three stages:

1. **tracklets** (:mod:`.smoother_tracklets`): forward constant-velocity passes with gated
   assignment cut the detections into tracklets; the later passes let a coasting tracklet move
   with the crowd flow of the previous pass (:class:`~socialfg.pipeline.relink.CrowdFlow`, the
   future included) for up to ``flow_max_miss_s``; each tracklet gets its smoothed state at both
   ends (forward and backward filters). A live tracklet that no detection matched may take a *weak*
   detection (scored in [``weak_score``, the threshold), farther than ``coast_exclusion_m`` from
   every detection: :func:`weak_detections`, :func:`~.smoother_tracklets.extend_with_weak`); a weak
   detection never starts a tracklet;
2. **re-linking** (:mod:`.relink`): tracklet ends are joined to later tracklet starts by one
   assignment, scored by where the crowd flow carries the first end and by the scans that saw
   free the space the bridge would cross; chains with fewer than ``min_hits`` detections are
   clutter and dropped;
3. **smoothing** (:mod:`.smoother_spans`, :mod:`.smoother_graph`): one GTSAM graph of every
   re-linked track over its whole life (robust detections, WNOA motion, the crowd flow as a
   velocity prior on the undetected states), then occlusion factors on the undetected states
   that would stand deep in seen-free space; marginal covariances from ``gtsam.Marginals``.

Output: one :class:`~socialfg.types.Tracks` per input step. A track is ``CONFIRMED`` where it has a
detection, ``BRIDGED`` between two of its detections, ``COASTING`` up to ``coast_s`` after its last
(and ``precoast_s`` before its first) detection while the extrapolation stays out of seen-free
space and away from other detections. The smoother never sees ground truth: only detections and
blind-spot grids.

Choice (ties): the crowd flow is the social term. Tie factors (:mod:`socialfg.factors.tie`) on the
bridged stretches would need a tie class per neighbour and the Python LM for every bridged track;
the flow prior is a built-in factor solved in C++, and it measured +1.1 IDF1 points on the
training robots (``flow_prior_sigma_mps = 0``: ablation). ``surfaces`` is accepted for the
pipeline's signature and not used.
"""
from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config, OfflineConfig
from socialfg.errors import InputError
from socialfg.graph.build import TieSurfaces
from socialfg.pipeline.relink import CrowdFlow, link_chains, link_costs
from socialfg.pipeline.smoother_graph import Smoothed, Span, smooth_spans
from socialfg.pipeline.smoother_spans import Visibility, chain_span, flow_velocity
from socialfg.pipeline.smoother_tracklets import backward_start_states, build_tracklets
from socialfg.types import BlindSpotGrid, Detections, Tracks, TrackStatus

logger = logging.getLogger(__name__)

@dataclass(frozen=True, slots=True)
class SmootherInput:
    """One scan's input to the smoother.

    Attributes:
        t: seconds, strictly increasing over a recording.
        detections: the detector's output above the score threshold (world frame).
        blind: the scan's blind-spot grid (``seen_free`` cells: a person there would have been
            seen); None when unknown (no visibility reasoning at that step).
        weak: the detector's output scored below the threshold; those at or above
            ``offline.weak_score`` may extend a tracklet, never start one; None: none.
    """

    t: float
    detections: Detections
    blind: BlindSpotGrid | None
    weak: Detections | None = None


class OfflineSmoother:
    """Tracks of a whole recording, smoothed with hindsight (module docstring).

    Args:
        cfg: ``graph`` (detection noise and m-estimator of the smoothing graph, Python LM settings)
            and ``sensing.range_max_m`` (coasting stops beyond the sensor range).
        offline: the smoother's settings.
        surfaces: tie cost surfaces; not used (module docstring, Choice).
    """

    def __init__(self, cfg: Config, offline: OfflineConfig = OfflineConfig(), surfaces: TieSurfaces | None = None):
        self.cfg, self.offline, self.surfaces = cfg, offline, surfaces

    def smooth(self, steps: Sequence[SmootherInput], progress: Callable[[int], None] | None = None) -> list[Tracks]:
        """Smooth a recording.

        Args:
            steps: the scans, in time order.
            progress: called with 1 after each step of the first forward pass; the later stages
                take about four times as long and report nothing.
        Returns:
            One :class:`Tracks` per step, same order, sorted by id; ids stable over the run, from
            1, in order of the tracks' first state.
        Raises:
            InputError: times not finite or not strictly increasing.
        """
        times = np.array([float(s.t) for s in steps], dtype=np.float64)
        if not np.all(np.isfinite(times)):
            raise InputError("OfflineSmoother.smooth: step times must be finite")
        bad = np.flatnonzero(np.diff(times) <= 0)
        if len(bad):
            k = int(bad[0]) + 1
            raise InputError(f"OfflineSmoother.smooth: step {k} at t = {times[k]} s is not after step {k - 1} "
                             f"at t = {times[k - 1]} s (times must strictly increase)")
        if len(steps) == 0:
            return []
        o = self.offline
        dets = [np.asarray(s.detections.pos, dtype=np.float64).reshape(-1, 2) for s in steps]
        weak = [weak_detections(s, z, min_score=o.weak_score, exclusion_m=o.coast_exclusion_m) for s, z in zip(steps, dets)]
        view = Visibility([s.blind for s in steps], self.cfg.sensing.range_max_m)
        # 1. tracklets: a short first pass, then passes coasting with the previous pass's crowd flow
        tracklets: list = []
        for n in range(1 + o.flow_passes):
            coasting = None
            if n:
                prev = CrowdFlow(tracklets, times, sigma_m=o.flow_sigma_m, sigma_v=o.flow_sigma_mps)
                coasting = flow_velocity(prev, o.flow_own_weight)
            tracklets = build_tracklets(times, dets, qc=o.tracklet_qc, sigma_z=o.tracklet_sigma_m,
                                        init_vel_std=o.init_vel_std_mps, gate_chi2=o.tracklet_gate_chi2,
                                        max_miss_s=o.flow_max_miss_s if n else o.tracklet_max_miss_s,
                                        max_miss_in_view_s=o.tracklet_max_in_view_s, seen_free=view.seen_free,
                                        flow=coasting, weak=weak, merge_radius_m=o.merge_radius_m,
                                        merge_speed_mps=o.merge_speed_mps)
            if n == 0 and progress is not None:
                for _ in steps:
                    progress(1)
        backward_start_states(tracklets, times, qc=o.tracklet_qc, sigma_z=o.tracklet_sigma_m,
                              init_vel_std=o.init_vel_std_mps)
        # 2. re-link across occlusions; drop clutter
        flow = CrowdFlow(tracklets, times, sigma_m=o.flow_sigma_m, sigma_v=o.flow_sigma_mps) if o.flow else None
        links = link_costs(tracklets, times, view.depth, qc=o.link_qc, max_gap_s=o.max_gap_s,
                           max_speed_mps=o.max_speed_mps, gate_chi2=o.link_gate_chi2, free_tol_m=o.free_tol_m,
                           free_penalty=o.free_penalty, min_hits=o.link_min_hits, flow=flow,
                           flow_own_weight=o.flow_own_weight, flow_qc=o.flow_qc)
        chains = [c for c in link_chains(len(tracklets), links, cost_max=o.link_cost_max)
                  if sum(tracklets[i].hits for i in c) >= o.min_hits
                  and (o.min_travel_m <= 0 or travel_m([tracklets[i] for i in c]) >= o.min_travel_m)]
        logger.debug("OfflineSmoother: %d tracklets, %d candidate links, %d tracks", len(tracklets), len(links),
                     len(chains))
        # 3. one graph of every track over its life
        spans = [chain_span(c, tracklets, times, view, flow, dets, coast_s=o.coast_s, precoast_s=o.precoast_s,
                            tol_m=o.free_tol_m, own_weight=o.flow_own_weight, exclusion_m=o.coast_exclusion_m,
                            flow_prior=o.flow_prior_sigma_mps > 0) for c in chains]
        sm = smooth_spans(spans, times, graph=self.cfg.graph, qc=o.motion_qc, vel_prior_sigma=o.vel_prior_sigma_mps,
                          max_iter=o.lm_max_iter, occlusion=view.surface if o.occlusion else None,
                          depth=view.depth, free_tol_m=o.free_tol_m, occlusion_sigma_m=o.occlusion_sigma_m,
                          flow_sigma=o.flow_prior_sigma_mps, occlusion_max_shift_m=o.occlusion_max_shift_m)
        return assemble(times, spans, sm)


def weak_detections(step: SmootherInput, strong: NDArray, *, min_score: float, exclusion_m: float) -> NDArray:
    """The weak detections (W, 2) one scan offers stage 1: scored at least ``min_score`` and farther
    than ``exclusion_m`` from every detection above the threshold.

    Choice: a weak peak that close to a detected person is that person's other leg or a ghost of
    them (the learned detector's NMS is 0.3 m), so feeding it to a tracklet that lost its own person
    would put a second track on the detected one; the same radius stops a coasting track
    (``coast_exclusion_m``)."""
    if step.weak is None or len(step.weak.pos) == 0:
        return np.zeros((0, 2))
    w = np.asarray(step.weak.pos, dtype=np.float64).reshape(-1, 2)[np.asarray(step.weak.score) >= min_score]
    if len(w) and len(strong) and exclusion_m > 0:
        w = w[np.min(np.linalg.norm(w[:, None] - strong[None], axis=-1), axis=1) > exclusion_m]
    return w


def travel_m(chain: Sequence) -> float:
    """How far a chain's detections get from its first one, metres (the chain's tracklets in time order).

    Choice: the motion confirmation of Vanilla-MOT (``tracking.confirm_motion_m``, the largest
    distance from the birth position), judged over the whole track with hindsight: a person who
    stands still before walking keeps the still part, which the online rule cannot confirm."""
    z = np.concatenate([tr.z for tr in chain])
    return float(np.max(np.linalg.norm(z - z[0], axis=1))) if len(z) else 0.0


def assemble(times: NDArray, spans: Sequence[Span], smoothed: Sequence[Smoothed]) -> list[Tracks]:
    """One :class:`Tracks` per step from the smoothed spans; ids 1.. in order of the spans' first step.

    ``hits`` counts the track's detections up to the step; ``age_s`` is the time since its last
    detection, and before its first detection (Choice: there is none to count from) the time
    until it.
    """
    order = sorted(range(len(spans)), key=lambda i: (spans[i].first, i))
    per_step: list[list[tuple]] = [[] for _ in times]
    for tid, i in enumerate(order, start=1):
        sp, s = spans[i], smoothed[i]
        det = np.isfinite(sp.z[:, 0])
        idx = np.flatnonzero(det)
        hits = np.cumsum(det)
        ts = times[sp.first:sp.first + sp.n]
        last_det = np.maximum.accumulate(np.where(det, np.arange(sp.n), -1))
        for k in range(sp.n):
            if det[k]:
                status, age = TrackStatus.CONFIRMED, 0.0
            elif idx[0] < k < idx[-1]:
                status, age = TrackStatus.BRIDGED, ts[k] - ts[last_det[k]]
            elif k > idx[-1]:
                status, age = TrackStatus.COASTING, ts[k] - ts[last_det[k]]
            else:
                status, age = TrackStatus.COASTING, ts[idx[0]] - ts[k]
            per_step[sp.first + k].append((tid, s.pos[k], s.vel[k], s.cov[k], status, int(hits[k]), float(age)))
    out = []
    for t, rows in zip(times, per_step):
        if not rows:
            out.append(Tracks(float(t), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)),
                              np.zeros((0, 4, 4)), np.zeros(0, np.int8), np.zeros(0, np.int64), np.zeros(0)))
            continue
        tid, pos, vel, cov, st, hits, age = zip(*rows)
        out.append(Tracks(float(t), np.array(tid, np.int64), np.array(pos), np.array(vel), np.array(cov),
                          np.array(st, np.int8), np.array(hits, np.int64), np.array(age)))
    return out
