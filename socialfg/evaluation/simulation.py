"""Replay a recorded crowd with one pedestrian replaced by the robot (paper §Real Crowd + Simulated Robot).

The robot follows the replaced person's path; at every frame of the recording it scans the
others with the simulated LiDAR, runs the detector and the tracker; the tie classes between the
tracked people come from their own history over the last t_c seconds (never from the ground
truth, except through the clearly named oracle detector's identities). Frames where the caller wants results are yielded as
:class:`FrameObservation`.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config
from socialfg.detection import make_detector, oracle_detections
from socialfg.geometry import heading_from_velocity
from socialfg.sensing import (
    BlindSpotMapper,
    blind_spot_grid,
    body_circles,
    local_grid,
    person_visibility,
    robot_path,
    simulate_scan,
)
from socialfg.ties import classify_window, window_arrays
from socialfg.tracking import Tracker, VanillaMOT
from socialfg.types import (BlindSpotGrid, Detections, Obstacles, RobotPath, Scan, TrackStatus, Tracks,
                            Trajectories)


@dataclass
class Belief:
    """What one tracker makes the robot believe at a frame (for a second tracker beside Vanilla-MOT).

    Attributes:
        detections: its tracks as detections; history: over the last t_c seconds, oldest first;
        tie, strong: (M, M) bool tie classes from that history.
    """

    detections: Detections
    history: list[Detections]
    tie: NDArray
    strong: NDArray


@dataclass
class FrameObservation:
    """What the robot perceived at one frame, plus the ground truth kept for the evaluation.

    Attributes:
        frame, t: frame index and seconds.
        robot_pos: (2,) metres, world; robot_heading: radians, world.
        gt_id, gt_pos, gt_vel: (P,), (P, 2) m, (P, 2) m/s: everybody but the robot (evaluation only).
        scan, blind: robot sensing outputs.
        detections: what the robot believes: confirmed and coasting tracks (velocities from the
            tracker), or the oracle's detections with their true identities.
        raw_detections: the detector's output on this scan (before tracking).
        history: the believed agents over the last t_c seconds, oldest first (the last is now).
        visible_frac, n_subtended: (P,) per ground-truth person (occlusion severity).
        tie, strong: (M, M) bool tie classes between the detections (from their history).
        timing_ms: per-stage wall time of this frame.
        beliefs: the same, per extra tracker (``robot_frames(extra_trackers=...)``), by name.
    """

    frame: int
    t: float
    robot_pos: NDArray
    robot_heading: float
    gt_id: NDArray
    gt_pos: NDArray
    gt_vel: NDArray
    scan: Scan
    blind: BlindSpotGrid
    detections: Detections
    visible_frac: NDArray
    n_subtended: NDArray
    tie: NDArray
    strong: NDArray
    raw_detections: Detections | None = None
    history: list[Detections] = field(default_factory=list)
    timing_ms: dict[str, float] = field(default_factory=dict)
    beliefs: dict[str, Belief] = field(default_factory=dict)


def sample_period_s(traj: Trajectories) -> float:
    """Seconds between consecutive annotated frames (median over agents' consecutive rows)."""
    frames = traj.frames
    if len(frames) < 2:
        return 1.0 / traj.fps
    step = float(np.median(np.diff(frames)))
    return step / traj.fps


@dataclass
class PerceptionRecord:
    """Per-frame record for the detection and tracking scores (every frame, not only the yielded).

    Attributes:
        frame: frame index.
        gt_id, gt_pos: (P,), (P, 2) everybody but the robot.
        in_range: (P,) bool within the LiDAR range; visible: (P,) bool hit by >= min_visible_rays rays.
        det_pos, det_score: (M, 2), (M,) the detector's raw output.
        track_id, track_pos, track_score: (K,), (K, 2), (K,) what the robot believes (tracks, or
            oracle detections); score 1 = confirmed, 0.5 = coasting.
        extra: per extra tracker, its ``(track_id, track_pos, track_score)``.
    """

    frame: int
    gt_id: NDArray
    gt_pos: NDArray
    in_range: NDArray
    visible: NDArray
    det_pos: NDArray
    det_score: NDArray
    track_id: NDArray
    track_pos: NDArray
    track_score: NDArray
    extra: dict[str, tuple[NDArray, NDArray, NDArray]] = field(default_factory=dict)


def tracks_as_detections(tracks: Tracks) -> Detections:
    """What the robot believes, in the detections type used downstream (ties, imputation).

    Choice: confirmed tracks score 1, coasting ones 0.5; the position covariance is the track's.
    """
    score = np.where(tracks.status == TrackStatus.CONFIRMED, 1.0, 0.5)
    return Detections(tracks.t, tracks.pos, tracks.vel, tracks.cov[:, :2, :2], score, tracks.track_id)


def robot_frames(
    traj: Trajectories,
    obstacles: Obstacles,
    robot_id: int,
    *,
    cfg: Config,
    rng: np.random.Generator,
    frame_filter: NDArray | None = None,
    path: RobotPath | None = None,
    on_frame: Callable[[PerceptionRecord], None] | None = None,
    extra_trackers: Mapping[str, Tracker] | None = None,
) -> Iterator[FrameObservation]:
    """Run the robot's perception along its path; yield the frames in ``frame_filter``.

    Per frame: LiDAR scan -> detector (``cfg.detection.detector``) -> tracker (Vanilla-MOT, except
    for the ``oracle`` detector whose true identities replace it) -> what the robot believes
    (``FrameObservation.detections``: tracks as detections, with velocities from the tracker) ->
    tie classes from the believed agents' last t_c seconds.

    Args:
        traj: the full trajectory table (the robot's row is removed from the crowd).
        obstacles: static walls.
        robot_id: the pedestrian the robot replaces.
        cfg: configuration.
        rng: randomness of the sensor noise and detector.
        frame_filter: (F,) int64 frames to yield (None = every frame of the path).
        path: a precomputed robot path (else built from ``traj``).
        on_frame: called at every frame with a :class:`PerceptionRecord` (detection/MOT scores).
        extra_trackers: more trackers fed the same thresholded detections as Vanilla-MOT (e.g. the
            factor-graph tracker, ``"fg"``); their beliefs come in ``FrameObservation.beliefs``
            and their tracks in ``PerceptionRecord.extra``. Ignored with the oracle detector.
    Yields:
        One :class:`FrameObservation` per requested frame, in time order.
    """
    path = path if path is not None else robot_path(traj, robot_id, cfg=cfg.sensing)
    wanted = set(int(f) for f in (path.frame if frame_filter is None else frame_filter))
    last_wanted = max(wanted) if wanted else -1
    dt = sample_period_s(traj)
    window = int(round(cfg.ties.t_c_s / dt)) + 1
    history: deque = deque(maxlen=window)
    mapper = BlindSpotMapper(cfg=cfg.sensing)
    sensing_rng, det_rng = rng.spawn(2)
    oracle = cfg.detection.detector == "oracle"
    detector = None if oracle else make_detector(cfg.detection)
    tracker = None if oracle else VanillaMOT(cfg.tracking)
    extra = {} if oracle or not extra_trackers else dict(extra_trackers)
    extra_hist = {name: deque(maxlen=window) for name in extra}
    for k, frame in enumerate(path.frame):
        if frame > last_wanted:
            break
        t0 = time.perf_counter()
        extra_ms: dict[str, float] = {}
        sl = traj.frame_slice(int(frame))
        ids = traj.agent_id[sl]
        keep = ids != robot_id
        ids, pos, vel = ids[keep], traj.pos[sl][keep], traj.vel[sl][keep]
        heading = heading_from_velocity(vel, ids, still_speed_mps=cfg.sensing.still_speed_mps)
        t = float(path.t[k])
        pose = np.array([path.pos[k, 0], path.pos[k, 1], path.heading[k]])
        circles, owner = body_circles(pos, vel, heading, ids, t, cfg=cfg.sensing)
        scan = simulate_scan(pose, circles, owner, obstacles, t=t, cfg=cfg.sensing, rng=sensing_rng)
        t1 = time.perf_counter()
        grid = local_grid(path.pos[k], cfg.sensing)
        want = int(frame) in wanted
        blind = blind_spot_grid(scan, grid, cfg=cfg.sensing, mapper=mapper) if (want or tracker) else None
        t1b = time.perf_counter()
        if oracle:
            raw = oracle_detections(scan, ids, pos, vel, cfg=cfg.detection, rng=det_rng)
            believed = raw
            t2 = t2t = time.perf_counter()
        else:
            raw = detector.detect(scan)  # all scores: the detection metrics sweep the threshold
            t2 = time.perf_counter()
            kept = _above(raw, cfg.detection.score_threshold)
            tracks = tracker.step(kept, t=t, blind=blind)
            believed = tracks_as_detections(tracks)
            t2t = time.perf_counter()
        extra_now = {}
        for name, trk in extra.items():
            te = time.perf_counter()
            extra_now[name] = tracks_as_detections(trk.step(kept, t=t, blind=blind))
            extra_hist[name].append(extra_now[name])
            extra_ms[name] = 1e3 * (time.perf_counter() - te)
        t2x = time.perf_counter()
        history.append(believed)
        vis = n_hit = n_sub = None
        if on_frame is not None or want:
            vis, n_hit, n_sub = person_visibility(scan, circles, owner, ids, cfg=cfg.sensing)
        t3 = time.perf_counter()
        if on_frame is not None:
            in_range = np.linalg.norm(pos - path.pos[k], axis=1) <= cfg.sensing.range_max_m
            on_frame(PerceptionRecord(int(frame), ids, pos, in_range, n_hit >= cfg.detection.min_visible_rays,
                                      raw.pos, raw.score, believed.track_id, believed.pos, believed.score,
                                      {n: (b.track_id, b.pos, b.score) for n, b in extra_now.items()}))
        if not want:
            continue
        pos_w, head_w = window_arrays(history, believed.track_id, still_speed_mps=cfg.ties.still_speed_mps)
        tie, strong = classify_window(pos_w, head_w, cfg=cfg.ties)
        t4 = time.perf_counter()
        beliefs = {}
        for name, b in extra_now.items():
            pw, hw = window_arrays(extra_hist[name], b.track_id, still_speed_mps=cfg.ties.still_speed_mps)
            bt, bs = classify_window(pw, hw, cfg=cfg.ties)
            beliefs[name] = Belief(b, list(extra_hist[name]), bt, bs)
        yield FrameObservation(
            frame=int(frame), t=t, robot_pos=path.pos[k].copy(), robot_heading=float(path.heading[k]),
            gt_id=ids, gt_pos=pos, gt_vel=vel, scan=scan, blind=blind, detections=believed,
            visible_frac=vis, n_subtended=n_sub, tie=tie, strong=strong, raw_detections=raw,
            history=list(history), beliefs=beliefs,
            timing_ms={"lidar": 1e3 * (t1 - t0), "blind_spot_map": 1e3 * (t1b - t1),
                       "detection": 1e3 * (t2 - t1b), "tracking": 1e3 * (t2t - t2),
                       **{f"tracking_{n}": v for n, v in extra_ms.items()},
                       "visibility": 1e3 * (t3 - t2x), "tie_classes": 1e3 * (t4 - t3)},
        )


def _above(det: Detections, threshold: float) -> Detections:
    keep = det.score >= threshold
    if np.all(keep):
        return det
    return Detections(det.t, det.pos[keep], det.vel[keep], det.cov[keep], det.score[keep], det.track_id[keep])
