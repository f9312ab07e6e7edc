"""The robot side, one scan at a time: what a real robot runs between its LiDAR and the imputation.

Composed like a Stone Soup tracker from its parts (a detector, a tracker and any number of extra
trackers fed the same detections, a blind-spot mapper): per scan, the blind-spot grid p(v(x)=0)
(paper §Crowd Imputation), the detector's output, the tracks, what the robot believes (tracks as
detections) over the last t_c seconds and the tie classes between the believed agents (paper
§Social Ties). It never reads ground truth: a simulated robot hands it scans (and, only for the
named ``oracle`` detector, the oracle's detections), a recorded bag the same scans.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dataclasses import replace

from socialfg.config import Config
from socialfg.detection import make_detector
from socialfg.detection.background import StaticReturnMap, reject_background
from socialfg.sensing import BlindSpotMapper, blind_spot_grid, local_grid
from socialfg.ties import classify_window, window_arrays
from socialfg.tracking import Tracker, VanillaMOT
from socialfg.types import BlindSpotGrid, Detections, Scan, Tracks, TrackStatus


@dataclass
class Belief:
    """What one tracker makes the robot believe at a scan.

    Attributes:
        detections: its tracks as detections; history: over the last t_c seconds, oldest first;
        tie, strong: (M, M) bool tie classes from that history.
    """

    detections: Detections
    history: list[Detections]
    tie: NDArray
    strong: NDArray


@dataclass(kw_only=True)
class PerceivedFrame:
    """What the robot perceived at one scan (no ground truth).

    Attributes:
        frame: the scan's index in its source (a recording's frame, or the bag's scan index).
        t: seconds.
        robot_pos: (2,) metres, world; robot_heading: radians, world (the scan's pose).
        scan, blind: the scan and its blind-spot grid.
        detections: what the robot believes: the primary tracker's confirmed and coasting tracks
            (velocities from the tracker), or the oracle's detections with their identities.
        raw_detections: the detector's output on this scan (every score, before the threshold).
        history: the believed agents over the last t_c seconds, oldest first (the last is now).
        tie, strong: (M, M) bool tie classes between the believed agents (from their history).
        timing_ms: per-stage wall time of this scan.
        beliefs: the same as ``detections``/``history``/``tie``/``strong``, per extra tracker.
    """

    frame: int
    t: float
    robot_pos: NDArray
    robot_heading: float
    scan: Scan
    blind: BlindSpotGrid
    detections: Detections
    tie: NDArray
    strong: NDArray
    raw_detections: Detections | None = None
    history: list[Detections] = field(default_factory=list)
    timing_ms: dict[str, float] = field(default_factory=dict)
    beliefs: dict[str, Belief] = field(default_factory=dict)


def tracks_as_detections(tracks: Tracks) -> Detections:
    """What the robot believes, in the detections type used downstream (ties, imputation).

    Choice: confirmed tracks score 1; coasting (and, offline, bridged) ones 0.5; the position
    covariance is the track's.
    """
    score = np.where(tracks.status == TrackStatus.CONFIRMED, 1.0, 0.5)
    return Detections(tracks.t, tracks.pos, tracks.vel, tracks.cov[:, :2, :2], score, tracks.track_id)


def history_len(cfg: Config, scan_period_s: float) -> int:
    """Scans in the t_c window of the tie classes (the current one included)."""
    return int(round(cfg.ties.t_c_s / scan_period_s)) + 1


def above_threshold(det: Detections, threshold: float) -> Detections:
    """The detections scoring at least ``threshold`` (what the trackers are fed)."""
    keep = det.score >= threshold
    if np.all(keep):
        return det
    return _subset(det, keep)


def score_band(det: Detections, low: float, high: float) -> Detections | None:
    """The detections scoring in [``low``, ``high``) (the offline smoother's weak ones); None if ``low >= high``."""
    if low >= high:
        return None
    return _subset(det, (det.score >= low) & (det.score < high))


def _subset(det: Detections, keep: NDArray) -> Detections:
    return Detections(det.t, det.pos[keep], det.vel[keep], det.cov[keep], det.score[keep], det.track_id[keep])


def belief_from_history(history: deque | list, *, cfg: Config) -> Belief:
    """A :class:`Belief` from a tracker's believed agents over the last t_c seconds (last = now):
    tie classes by :func:`socialfg.ties.classify_window` on their window."""
    now = history[-1]
    pos_w, head_w = window_arrays(history, now.track_id, still_speed_mps=cfg.ties.still_speed_mps)
    tie, strong = classify_window(pos_w, head_w, cfg=cfg.ties)
    return Belief(now, list(history), tie, strong)


def motion_confirmed(cfg: Config) -> Config:
    """With the background map on (a recorded bag: furniture), every tracker confirms by motion:
    Vanilla-MOT and the fg tracker's front end need ``background.confirm_motion_m`` of travel
    before a track is confirmed (``tracking.confirm_motion_m``), and the offline smoother drops
    tracks that never travel that far (``offline.min_travel_m``). Off, ``cfg`` unchanged."""
    bg = cfg.background
    if not bg.enabled or bg.confirm_motion_m <= 0:
        return cfg
    return replace(cfg, tracking=replace(cfg.tracking, confirm_motion_m=max(cfg.tracking.confirm_motion_m,
                                                                            bg.confirm_motion_m)),
                   offline=replace(cfg.offline, min_travel_m=max(cfg.offline.min_travel_m, bg.confirm_motion_m)))


def background_rules(cfg: Config) -> Config:
    """A recorded bag's rules (the background map on): :func:`motion_confirmed`, and no weak
    detections for the offline smoother unless ``background.weak_detections`` (on real clutter they
    cost more than they bring; docs/choices.md). Off, ``cfg`` unchanged."""
    cfg = motion_confirmed(cfg)
    bg = cfg.background
    if not bg.enabled or bg.weak_detections:
        return cfg
    return replace(cfg, offline=replace(cfg.offline, weak_score=1.0))


@dataclass(frozen=True, slots=True)
class ScanInput:
    """What an offline smoother needs of one scan: its time, thresholded detections, blind grid, and
    the weak detections (scored in [``offline.weak_score``, the threshold)); None when that band is empty."""

    t: float
    detections: Detections
    blind: BlindSpotGrid | None
    weak: Detections | None = None


class RobotPipeline:
    """Detector -> trackers -> beliefs and tie classes, one scan at a time (module docstring).

    Args:
        cfg: configuration (``detection``, ``tracking``, ``ties``, ``sensing`` for the grid and
            the blind-spot rule: range limits and field of view of the scans it will get).
        history_len: scans kept for the tie classes (``t_c`` / scan period + 1).
        trackers: extra trackers fed the same thresholded detections as the primary Vanilla-MOT
            (e.g. ``{"fg": GraphTracker(...)}``); their beliefs come in ``PerceivedFrame.beliefs``.
        record: keep every scan's :class:`ScanInput` in :attr:`inputs` (for offline smoothing).
        background: with ``cfg.background.enabled``, the static-return map to reject detections on
            (offline: built from the whole recording beforehand); None = one built online from the
            scans seen so far. With the map on, Vanilla-MOT also confirms tracks by motion
            (``background.confirm_motion_m``): what does not move is not a walking person.

    With the ``oracle`` detector (``cfg.detection.detector``) there is no detector and no tracker:
    :meth:`perceive` must be given the oracle's detections.
    """

    def __init__(self, cfg: Config, *, history_len: int, trackers: Mapping[str, Tracker] | None = None,
                 record: bool = False, background: StaticReturnMap | None = None) -> None:
        self.cfg = cfg
        self.oracle = cfg.detection.detector == "oracle"
        self.detector = None if self.oracle else make_detector(cfg.detection)
        bg = cfg.background
        self.background = (background or StaticReturnMap(bg)) if bg.enabled and not self.oracle else None
        self.background_online = self.background is not None and background is None
        tracking = motion_confirmed(cfg).tracking if self.background is not None else cfg.tracking
        self.tracker = None if self.oracle else VanillaMOT(tracking)
        self.extra = {} if self.oracle or not trackers else dict(trackers)
        self.mapper = BlindSpotMapper(cfg=cfg.sensing)
        self.history: deque = deque(maxlen=history_len)
        self.extra_history = {name: deque(maxlen=history_len) for name in self.extra}
        self.record = record
        self.inputs: list[ScanInput] = []
        self.last_tracks: dict[str, Detections] = {}  # the latest believed agents, per tracker
        self.last_raw: Detections | None = None  # the detector's latest output
        self.last_track_objects: dict[str, Tracks] = {}  # the latest Tracks, per tracker (not with the oracle)

    def perceive(self, scan: Scan, *, frame: int, want: bool = True,
                 oracle: Detections | None = None) -> PerceivedFrame | None:
        """Process one scan; return what the robot perceived, or None when ``want`` is false
        (the trackers still advance: every scan of a run must go through them, in time order).

        Args:
            scan: the scan (pose = the sensor's pose, world frame).
            frame: its index in the source.
            want: build the full :class:`PerceivedFrame` (tie classes, beliefs).
            oracle: the oracle detector's detections (only with ``detection.detector = "oracle"``).
        """
        cfg = self.cfg
        t = float(scan.t)
        t0 = time.perf_counter()
        grid = local_grid(scan.pose[:2], cfg.sensing)
        blind = blind_spot_grid(scan, grid, cfg=cfg.sensing, mapper=self.mapper) if (want or self.tracker) else None
        t1 = time.perf_counter()
        kept = None
        if self.oracle:
            if oracle is None:
                raise ValueError("RobotPipeline.perceive: the oracle detector needs the oracle's detections")
            raw = believed = oracle
            t2 = t3 = time.perf_counter()
        else:
            raw = self.detector.detect(scan)  # all scores: the detection metrics sweep the threshold
            if self.background is not None:
                if self.background_online:  # causal: this scan and the ones before it
                    self.background.update(scan)
                raw = reject_background(raw, self.background, cfg.background, scan)
            t2 = time.perf_counter()
            kept = above_threshold(raw, cfg.detection.score_threshold)
            tracks = self.tracker.step(kept, t=t, blind=blind)
            self.last_track_objects["vanilla"] = tracks
            believed = tracks_as_detections(tracks)
            t3 = time.perf_counter()
        self.last_raw = raw
        if self.record and kept is not None:
            weak = score_band(raw, cfg.offline.weak_score, cfg.detection.score_threshold)
            self.inputs.append(ScanInput(t, kept, blind, weak))
        extra_ms: dict[str, float] = {}
        self.last_tracks = {"vanilla": believed}
        for name, trk in self.extra.items():
            te = time.perf_counter()
            tracks = trk.step(kept, t=t, blind=blind)
            self.last_track_objects[name] = tracks
            now = tracks_as_detections(tracks)
            self.extra_history[name].append(now)
            self.last_tracks[name] = now
            extra_ms[f"tracking_{name}"] = 1e3 * (time.perf_counter() - te)
        self.history.append(believed)
        if not want:
            return None
        t4 = time.perf_counter()
        own = belief_from_history(self.history, cfg=cfg)
        beliefs = {name: belief_from_history(h, cfg=cfg) for name, h in self.extra_history.items()}
        t5 = time.perf_counter()
        return PerceivedFrame(
            frame=int(frame), t=t, robot_pos=np.asarray(scan.pose[:2]).copy(), robot_heading=float(scan.pose[2]),
            scan=scan, blind=blind, detections=believed, tie=own.tie, strong=own.strong, raw_detections=raw,
            history=own.history, beliefs=beliefs,
            timing_ms={"blind_spot_map": 1e3 * (t1 - t0), "detection": 1e3 * (t2 - t1), "tracking": 1e3 * (t3 - t2),
                       **extra_ms, "tie_classes": 1e3 * (t5 - t4)})
