"""A simulated robot in a recorded crowd (paper §Real Crowd + Simulated Robot), as a source of scans.

The robot follows the replaced pedestrian's path; at every frame of the recording it scans the
others with the simulated LiDAR (:func:`socialfg.sensing.scan_frames`) and hands the scan to the
robot-side :class:`~socialfg.pipeline.RobotPipeline` (detector, trackers, tie classes), exactly as
a recorded bag does. The crowd's ground truth travels beside what the robot perceived, in the same
:class:`FrameObservation`, for the evaluation only; it reaches the robot side only through the
clearly named ``oracle`` detector.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config
from socialfg.detection import oracle_detections
from socialfg.pipeline.robot import PerceivedFrame, RobotPipeline, history_len
from socialfg.sensing import person_visibility, robot_path, scan_frames
from socialfg.tracking import Tracker
from socialfg.types import Obstacles, RobotPath, Trajectories


@dataclass(kw_only=True)
class FrameObservation(PerceivedFrame):
    """What the robot perceived at one frame (:class:`PerceivedFrame`), plus the ground truth kept
    for the evaluation.

    Attributes:
        gt_id, gt_pos, gt_vel: (P,), (P, 2) m, (P, 2) m/s: everybody but the robot (evaluation only).
        visible_frac, n_subtended: (P,) per ground-truth person (occlusion severity).
    """

    gt_id: NDArray
    gt_pos: NDArray
    gt_vel: NDArray
    visible_frac: NDArray
    n_subtended: NDArray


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


def sample_period_s(traj: Trajectories) -> float:
    """Seconds between consecutive annotated frames (median over consecutive frame numbers)."""
    frames = traj.frames
    if len(frames) < 2:
        return 1.0 / traj.fps
    step = float(np.median(np.diff(frames)))
    return step / traj.fps


def eval_frames(traj: Trajectories, robot_id: int, *, cfg: Config, split_frame: int | None = None,
                end_frame: int | None = None) -> NDArray:
    """Frames of the robot's path to evaluate: after t_c of history, every ``eval_period_s``, at most
    ``evaluation.max_frames`` (0 = all); only frames ``>= split_frame`` and ``< end_frame`` when given."""
    frames = traj.frame[traj.agent_id == robot_id]
    if split_frame is not None:
        frames = frames[frames >= split_frame]
    if end_frame is not None:
        frames = frames[frames < end_frame]
    if len(frames) == 0:
        return frames
    dt = sample_period_s(traj)
    skip = int(np.ceil(cfg.ties.t_c_s / dt))
    stride = max(1, int(round(cfg.evaluation.eval_period_s / dt)))
    out = frames[skip::stride]
    if cfg.evaluation.max_frames > 0:
        out = out[: cfg.evaluation.max_frames]
    return out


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
    pipeline: RobotPipeline | None = None,
) -> Iterator[FrameObservation]:
    """Run the robot's perception along its path; yield the frames in ``frame_filter``.

    Per frame: LiDAR scan (:func:`socialfg.sensing.scan_frames`) -> :meth:`RobotPipeline.perceive`
    (detector ``cfg.detection.detector`` -> Vanilla-MOT, except for the ``oracle`` detector whose
    true identities replace it -> beliefs and tie classes) -> plus, apart, the ground truth.

    Args:
        traj: the full trajectory table (the robot's row is removed from the crowd).
        obstacles: static walls.
        robot_id: the pedestrian the robot replaces.
        cfg: configuration.
        rng: randomness of the sensor noise and the oracle's noise.
        frame_filter: (F,) int64 frames to yield (None = every frame of the path).
        path: a precomputed robot path (else built from ``traj``).
        on_frame: called at every frame with a :class:`PerceptionRecord` (detection/MOT scores).
        extra_trackers: more trackers fed the same thresholded detections as Vanilla-MOT (e.g. the
            factor-graph tracker, ``"fg"``); their beliefs come in ``FrameObservation.beliefs``
            and their tracks in ``PerceptionRecord.extra``. Ignored with the oracle detector.
        pipeline: the robot pipeline to feed (e.g. one that records its inputs for offline
            smoothing); by default a new one with ``extra_trackers``.
    Yields:
        One :class:`FrameObservation` per requested frame, in time order.
    """
    path = path if path is not None else robot_path(traj, robot_id, cfg=cfg.sensing)
    wanted = set(int(f) for f in (path.frame if frame_filter is None else frame_filter))
    last_wanted = max(wanted) if wanted else -1
    robot = pipeline if pipeline is not None else RobotPipeline(
        cfg, history_len=history_len(cfg, sample_period_s(traj)), trackers=extra_trackers)
    sensing_rng, det_rng = rng.spawn(2)
    t_scan = time.perf_counter()
    for sf in scan_frames(traj, obstacles, robot_id, cfg=cfg.sensing, rng=sensing_rng, path=path):
        if sf.frame > last_wanted:
            break
        lidar_ms = 1e3 * (time.perf_counter() - t_scan)
        want = sf.frame in wanted
        oracle = (oracle_detections(sf.scan, sf.gt_id, sf.gt_pos, sf.gt_vel, cfg=cfg.detection, rng=det_rng)
                  if robot.oracle else None)
        seen = robot.perceive(sf.scan, frame=sf.frame, want=want, oracle=oracle)
        tv = time.perf_counter()
        vis = n_hit = n_sub = None
        if on_frame is not None or want:
            vis, n_hit, n_sub = person_visibility(sf.scan, sf.circles, sf.owner, sf.gt_id, cfg=cfg.sensing)
        vis_ms = 1e3 * (time.perf_counter() - tv)
        if on_frame is not None:
            believed = robot.last_tracks["vanilla"]
            raw = seen.raw_detections if seen is not None else robot.last_raw
            in_range = np.linalg.norm(sf.gt_pos - sf.scan.pose[:2], axis=1) <= cfg.sensing.range_max_m
            on_frame(PerceptionRecord(sf.frame, sf.gt_id, sf.gt_pos, in_range, n_hit >= cfg.detection.min_visible_rays,
                                      raw.pos, raw.score, believed.track_id, believed.pos, believed.score,
                                      {n: (b.track_id, b.pos, b.score) for n, b in robot.last_tracks.items()
                                       if n != "vanilla"}))
        if want:
            fields = {k: getattr(seen, k) for k in PerceivedFrame.__dataclass_fields__}
            fields["timing_ms"] = {"lidar": lidar_ms, **seen.timing_ms, "visibility": vis_ms}
            yield FrameObservation(**fields, gt_id=sf.gt_id, gt_pos=sf.gt_pos, gt_vel=sf.gt_vel,
                                   visible_frac=vis, n_subtended=n_sub)
        t_scan = time.perf_counter()
