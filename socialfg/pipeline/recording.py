"""The robot side over a whole recording: scans in; tracks, q(x) and hypotheses out.

Offline smoothing of a recorded run (``socialfg smooth``, a bag or a simulated robot):

1. every scan, in time order, through :class:`~socialfg.pipeline.robot.RobotPipeline`
   (detector -> Vanilla-MOT and the online factor-graph tracker);
2. the offline smoother (:mod:`socialfg.pipeline.smoother`) over the whole run: tracklets broken by
   occlusion re-linked with the future scans, and smoothed in both directions;
3. without a walkable prior in the model, the recording's own (:func:`recording_walkable`);
4. at every imputed scan, Algorithm 1 on the smoothed tracks (their tie classes from the last t_c
   seconds of smoothed positions) and each hypothesis refined in its graph
   (:func:`~socialfg.pipeline.frame.fg_frame`).

No ground truth anywhere: the evaluation of simulated robots scores what this returns.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config
from socialfg.errors import InputError
from socialfg.pipeline.frame import fg_frame, tie_lookup
from socialfg.pipeline.robot import (
    Belief,
    PerceivedFrame,
    RobotPipeline,
    ScanInput,
    background_rules,
    belief_from_history,
    history_len,
    motion_confirmed,
    tracks_as_detections,
)
from socialfg.types import (
    Hypothesis,
    OccupancyGrid,
    Scan,
    SocialModel,
    Tracks,
    TrackStatus,
)

Advance = Callable[[int], None]
Progress = Callable[[str, int], Advance]


def _no_progress(stage: str, total: int) -> Advance:
    return lambda n=1: None


@dataclass
class RecordingEstimate:
    """What the robot side makes of a whole recording.

    Attributes:
        t: (T,) seconds of the scans; poses: (T, 3) sensor poses (x, y m; theta rad; world).
        tracks: per tracker, one :class:`Tracks` per scan: ``"vanilla"`` (Vanilla-MOT), ``"fg"``
            (the online factor-graph tracker), ``"fg_offline"`` (the offline smoother, when run).
        primary: the tracker whose tracks the imputation used (``"fg_offline"`` or ``"fg"``).
        imputed: (J,) int64 indices of the scans where the imputation ran.
        occupancy: J occupancy maps q(x) (before any virtual agent).
        hypotheses: J lists of refined hypotheses, best first.
        blind: the blind-spot grid of each imputed scan (J).
        timing_ms: per stage, milliseconds per scan (list over scans, or over imputed scans).
        detections: per scan, the detections the trackers were given (above the score threshold,
            after background rejection when it is on).
    """

    t: NDArray
    poses: NDArray
    tracks: dict[str, list[Tracks]]
    primary: str
    imputed: NDArray
    occupancy: list[OccupancyGrid]
    hypotheses: list[list[Hypothesis]]
    blind: list
    timing_ms: dict[str, list[float]] = field(default_factory=dict)
    detections: list = field(default_factory=list)


def check_times(scans: Sequence[Scan], source: str = "recording") -> NDArray:
    """(T,) scan times; raises InputError unless there is a scan and the times strictly increase."""
    if len(scans) == 0:
        raise InputError(f"{source}: no scans")
    t = np.array([s.t for s in scans], dtype=np.float64)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        raise InputError(f"{source}: scan {i} at t = {t[i]:.9f} s is not after scan {i - 1} at t = {t[i - 1]:.9f} s")
    return t


def scan_period_s(t: NDArray) -> float:
    """Median seconds between scans (1/10 s for a single scan)."""
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.1


def offline_beliefs(smoothed: Sequence[Tracks], indices: Sequence[int], *, history_len: int,
                    cfg: Config) -> dict[int, Belief]:
    """The smoothed tracks as beliefs at ``indices``: the believed agents of the last ``history_len``
    scans (the t_c window) and their tie classes, as the online trackers' beliefs are built."""
    out = {}
    for j in indices:
        lo = max(0, j - history_len + 1)
        out[int(j)] = belief_from_history([tracks_as_detections(s) for s in smoothed[lo: j + 1]], cfg=cfg)
    return out


def recording_walkable(tracks: Sequence[Tracks], *, cfg: Config):
    """Where people walked in this recording, known with hindsight: the positions of every track at
    the scans where it was detected, dilated by ``smoothing.walkable_dilate_m``
    (:func:`socialfg.imputation.walkable_map`, no walls known). None without any detected track.

    Choice: a model pooled over other recordings carries no walkable prior (each is a map of its
    own scene's frame); the recording supplies its own, as a dataset's training split does.
    Calibrated models are fitted with their scene's walkable prior, so q sees the same kind of mask.
    """
    from socialfg.imputation import walkable_map

    pos = [tr.pos[tr.status == TrackStatus.CONFIRMED] for tr in tracks]
    pos = np.concatenate(pos) if pos else np.zeros((0, 2))
    if len(pos) == 0:
        return None
    return walkable_map(pos, dilate_m=cfg.smoothing.walkable_dilate_m)


def imputed_indices(t: NDArray, *, cfg: Config) -> NDArray:
    """(J,) scans to impute: after t_c seconds of history, one every ``smoothing.impute_period_s``
    (0 = every scan)."""
    start = t[0] + cfg.ties.t_c_s - 1e-9
    out, next_t = [], -np.inf
    for i, ti in enumerate(t):
        if ti >= start and ti >= next_t - 1e-9:
            out.append(i)
            next_t = ti + cfg.smoothing.impute_period_s
    return np.asarray(out, dtype=np.int64)


def run_recording(scans: Sequence[Scan], model: SocialModel, *, cfg: Config, rng: np.random.Generator,
                  progress: Progress = _no_progress, source: str = "recording") -> RecordingEstimate:
    """Steps 1-4 of the module docstring over ``scans`` (time order, sensor poses in the world).

    Args:
        scans: the recording; ``cfg.sensing`` must describe their range limits (the blind-spot rule).
        model: the social model (tie histograms, calibration, gate; its walkable prior when the
            recording shares the frame it was learned in).
        cfg: configuration; ``smoothing.offline`` picks the smoother's tracks or the online ones.
        rng: the imputation's randomness (one child per imputed scan).
        progress: progress-bar factory.
        source: names the recording in error messages.
    Raises:
        InputError: no scans, times not increasing, or the ``oracle`` detector (it needs ground truth).
    """
    from socialfg.graph.build import TieSurfaces
    from socialfg.graph.tracker import GraphTracker

    if cfg.detection.detector == "oracle":
        raise InputError(f"{source}: the oracle detector reads ground truth; a recording has none "
                         "(use --detector learned or geometric)")
    t = check_times(scans, source)
    cfg = background_rules(cfg)
    hist = history_len(cfg, scan_period_s(t))
    surfaces = TieSurfaces.from_model(model.ties)
    background = None
    if cfg.background.enabled and cfg.background.offline:  # hindsight: the map of the whole recording
        from socialfg.detection.background import StaticReturnMap

        background = StaticReturnMap.from_scans(scans, cfg.background)
    robot = RobotPipeline(cfg, history_len=hist, trackers={"fg": GraphTracker.from_config(cfg, surfaces)},
                          record=True, background=background)
    tracks: dict[str, list[Tracks]] = {"vanilla": [], "fg": []}
    timing: dict[str, list[float]] = {}
    advance = progress("scans", len(scans))
    for i, scan in enumerate(scans):
        t0 = time.perf_counter()
        robot.perceive(scan, frame=i, want=False)
        timing.setdefault("perception", []).append(1e3 * (time.perf_counter() - t0))
        for name in tracks:
            tracks[name].append(robot.last_track_objects[name])
        advance(1)
    primary = "fg"
    if cfg.smoothing.offline:
        tracks["fg_offline"] = smooth_offline(robot.inputs, cfg=cfg, surfaces=surfaces, progress=progress,
                                              timing=timing)
        primary = "fg_offline"
    if model.walkable is None and cfg.imputation.use_walkable and cfg.smoothing.recording_walkable:
        model = replace(model, walkable=recording_walkable(tracks[primary], cfg=cfg))
    idx = imputed_indices(t, cfg=cfg)
    beliefs = offline_beliefs(tracks[primary], idx, history_len=hist, cfg=cfg)
    lookup = tie_lookup(model.ties, cfg)
    if cfg.smoothing.hypotheses > 0:
        cfg = replace(cfg, imputation=replace(cfg.imputation, hypotheses=cfg.smoothing.hypotheses))
    occ, hyps, blinds = [], [], []
    advance = progress("imputation", len(idx))
    for j, r in zip(idx.tolist(), rng.spawn(max(1, len(idx)))):
        scan, b = scans[j], beliefs[j]
        blind = robot.inputs[j].blind
        frame = PerceivedFrame(frame=j, t=float(t[j]), robot_pos=np.asarray(scan.pose[:2]).copy(),
                               robot_heading=float(scan.pose[2]), scan=scan, blind=blind, detections=b.detections,
                               tie=b.tie, strong=b.strong, history=b.history, beliefs={primary: b})
        ref, q, times = fg_frame(frame, model, lookup, surfaces, cfg=cfg, rng=r, covariances=True, tracker=primary)
        occ.append(q)
        hyps.append(ref.hypotheses)
        blinds.append(blind)
        for k, v in times.items():
            timing.setdefault(k, []).append(v)
        advance(1)
    poses = np.array([s.pose for s in scans], dtype=np.float64).reshape(-1, 3)
    return RecordingEstimate(t, poses, tracks, primary, idx, occ, hyps, blinds, timing,
                             detections=[s.detections for s in robot.inputs])


def smooth_offline(inputs: Sequence[ScanInput], *, cfg: Config, surfaces, progress: Progress = _no_progress,
                   timing: dict[str, list[float]] | None = None) -> list[Tracks]:
    """The offline smoother (:class:`~socialfg.pipeline.smoother.OfflineSmoother`) over a run's
    recorded scan inputs: one smoothed :class:`Tracks` per scan."""
    from socialfg.pipeline.smoother import OfflineSmoother, SmootherInput

    t0 = time.perf_counter()
    steps = [SmootherInput(s.t, s.detections, s.blind, s.weak) for s in inputs]
    out = OfflineSmoother(cfg, cfg.offline, surfaces).smooth(steps, progress=progress("smoother", len(steps)))
    if timing is not None:
        timing["smoother"] = [1e3 * (time.perf_counter() - t0) / max(1, len(steps))]
    return out
