"""Detection and tracking scores of the robot's perception (detector AP, Vanilla-MOT MOT metrics).

The simulation calls ``on_frame`` with a :class:`PerceptionRecord` at every frame; a
:class:`PerceptionLog` keeps them as flat arrays (cacheable as ``.npz``) and
:func:`perception_scores` pools the logs of several robots.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from socialfg.atomic import atomic_path
from socialfg.detection.metrics import detection_scores
from socialfg.config import Config
from socialfg.simulation import FrameObservation, PerceptionRecord
from socialfg.tracking.io import write_mot_rows
from socialfg.tracking.metrics import MotScorer

ROBOT_ID_STRIDE = 10_000_000  # ids of different robots' runs never collide in one MOT accumulator


@dataclass
class PerceptionLog:
    """Flat per-row arrays of a robot's perception records; ``*_f`` is the record index."""

    frames: list[int] = field(default_factory=list)
    gt: list[NDArray] = field(default_factory=list)  # rows (f, id, x, y, in_range, visible)
    det: list[NDArray] = field(default_factory=list)  # rows (f, x, y, score)
    trk: list[NDArray] = field(default_factory=list)  # rows (f, id, x, y, score)
    extra: dict[str, list[NDArray]] = field(default_factory=dict)  # per extra tracker, rows as trk

    def __call__(self, rec: PerceptionRecord) -> None:
        f = len(self.frames)
        self.frames.append(rec.frame)
        n, m = len(rec.gt_id), len(rec.det_pos)
        self.gt.append(np.column_stack([np.full(n, f), rec.gt_id, rec.gt_pos, rec.in_range, rec.visible]))
        self.det.append(np.column_stack([np.full(m, f), rec.det_pos.reshape(m, 2), rec.det_score]))
        self.trk.append(track_rows(f, rec.track_id, rec.track_pos, rec.track_score))
        for name, (tid, tpos, tscore) in rec.extra.items():
            self.extra.setdefault(name, []).append(track_rows(f, tid, tpos, tscore))

    def arrays(self) -> dict[str, NDArray]:
        cat = lambda parts, w: np.concatenate(parts).reshape(-1, w) if parts else np.zeros((0, w))  # noqa: E731
        return {"frames": np.asarray(self.frames, dtype=np.int64), "gt": cat(self.gt, 6),
                "det": cat(self.det, 4), "trk": cat(self.trk, 5),
                **{self.track_key(name): cat(parts, 5) for name, parts in self.extra.items()}}

    def trackers(self) -> list[str]:
        """Names of the tracks logged: ``"vanilla"`` (the primary tracker) and the extra ones."""
        return ["vanilla", *self.extra]

    @staticmethod
    def track_key(tracker: str) -> str:
        """The key of a tracker's rows in :meth:`arrays` (and in the saved ``.npz``)."""
        return "trk" if tracker == "vanilla" else f"trk_{tracker}"

    def save(self, path: Path) -> None:
        with atomic_path(path, ".npz") as tmp:
            np.savez_compressed(tmp, **self.arrays())

    @staticmethod
    def load(path: Path) -> "PerceptionLog":
        with np.load(path) as z:
            log = PerceptionLog()
            log.frames = z["frames"].tolist()
            log.gt, log.det, log.trk = [z["gt"]], [z["det"]], [z["trk"]]
            log.extra = {k[4:]: [z[k]] for k in z.files if k.startswith("trk_")}
        return log


def track_rows(f: int, track_id: NDArray, pos: NDArray, score: NDArray) -> NDArray:
    k = len(track_id)
    return np.column_stack([np.full(k, f), track_id, np.asarray(pos).reshape(k, 2), score])


def write_track_files(logs: dict[int, PerceptionLog], out_dir: Path, *, tracker: str = "vanilla") -> list[Path]:
    """One tracker's tracks per robot run: ``tracks/robot_<id>.txt`` (MOTChallenge style) and
    ``tracks.parquet``; for a tracker other than ``vanilla`` the names get ``_<tracker>``
    (``tracks/robot_<id>_fg.txt``, ``tracks_fg.parquet``). Logs without that tracker are skipped.

    MOT text layout: :mod:`socialfg.tracking.io` (conf 1 = confirmed, 0.5 = coasting).
    Returns the files written.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    (out_dir / "tracks").mkdir(parents=True, exist_ok=True)
    cols: dict[str, list] = {"robot": [], "frame": [], "track_id": [], "x": [], "y": [], "conf": []}
    sfx = "" if tracker == "vanilla" else f"_{tracker}"
    written: list[Path] = []
    for robot, log in logs.items():
        if tracker not in log.trackers():
            continue
        a = log.arrays()
        frames = np.asarray(a["frames"])
        trk = a[PerceptionLog.track_key(tracker)]
        fr = frames[trk[:, 0].astype(np.int64)] if len(trk) else np.zeros(0, np.int64)
        written.append(write_mot_rows(out_dir / "tracks" / f"robot_{robot}{sfx}.txt", fr, trk[:, 1].astype(np.int64),
                                      trk[:, 2:4], trk[:, 4]))
        cols["robot"] += [robot] * len(fr)
        cols["frame"] += fr.tolist()
        cols["track_id"] += trk[:, 1].astype(np.int64).tolist()
        cols["x"] += trk[:, 2].tolist()
        cols["y"] += trk[:, 3].tolist()
        cols["conf"] += trk[:, 4].tolist()
    with atomic_path(out_dir / f"tracks{sfx}.parquet") as tmp:
        pq.write_table(pa.table(cols), tmp)
    return [out_dir / f"tracks{sfx}.parquet", *written]


def _split(rows: NDArray, n: int) -> list[NDArray]:
    """Rows grouped by their record index 0..n-1 (rows are in record order)."""
    idx = rows[:, 0].astype(np.int64) if len(rows) else np.zeros(0, np.int64)
    cuts = np.searchsorted(idx, np.arange(1, n))
    return np.split(rows, cuts)


def perception_scores(logs: list[PerceptionLog], *, detector: str) -> dict[str, Any]:
    """Pooled detection AP/F1 and MOT metrics over robots.

    Detection: every frame's raw detections against the people visible in that scan (hit by at
    least ``min_visible_rays`` rays). Tracking: each tracker's believed agents (Vanilla-MOT's, and
    those of extra trackers such as ``fg``) against all people within sensor range (``tracking``:
    hidden ones included, a robot must not forget them)
    and against the visible ones only (``tracking_visible``); 0.5 m Euclidean threshold.
    """
    det_frames = []
    names = sorted({n for log in logs for n in log.trackers()}, key=lambda n: (n != "vanilla", n))
    mot_all = {n: MotScorer(hota=True) for n in names}
    mot_vis = {n: MotScorer() for n in names}
    for r, log in enumerate(logs):
        a = log.arrays()
        n = len(a["frames"])
        off = r * ROBOT_ID_STRIDE
        gts = _split(a["gt"], n)
        for gt, det in zip(gts, _split(a["det"], n)):
            visible = gt[:, 5] > 0
            det_frames.append((det[:, 1:3], det[:, 3], gt[visible, 2:4]))
        for name in log.trackers():
            rows = a[PerceptionLog.track_key(name)]
            for gt, trk in zip(gts, _split(rows, n)):
                in_range, visible = gt[:, 4] > 0, gt[:, 5] > 0
                gid = gt[:, 1].astype(np.int64) + off
                tid = trk[:, 1].astype(np.int64) + off
                mot_all[name].add_frame(gid[in_range], gt[in_range, 2:4], tid, trk[:, 2:4])
                mot_vis[name].add_frame(gid[visible], gt[visible, 2:4], tid, trk[:, 2:4])
    scores = detection_scores(det_frames) if det_frames else {"ap_0.3": 0.0, "ap_0.5": 0.0, "peak_f1": 0.0}
    return {"detection": {"detector": detector, **scores},
            "tracking": {n: m.summary() for n, m in mot_all.items()},
            "tracking_visible": {n: m.summary() for n, m in mot_vis.items()}}


def attach_offline_beliefs(observations: list[FrameObservation], robot, plog: PerceptionLog, surfaces, *,
                           cfg: Config, history: int) -> float:
    """Method ``fg_offline``: the offline smoother over every scan of the run (never the ground
    truth), its tracks logged for the MOT scores and attached to each observation as the belief
    ``"fg_offline"``. Returns the smoother's ms per scan."""
    from socialfg.pipeline.recording import offline_beliefs, smooth_offline

    if not robot.inputs:  # the oracle detector: no tracks to smooth
        return 0.0
    timing: dict[str, list[float]] = {}
    smoothed = smooth_offline(robot.inputs, cfg=cfg, surfaces=surfaces, timing=timing)
    plog.extra["fg_offline"] = [track_rows(f, tr.track_id, tr.pos, np.where(tr.status == 1, 1.0, 0.5))
                                for f, tr in enumerate(smoothed)]
    index = {fr: i for i, fr in enumerate(plog.frames)}
    beliefs = offline_beliefs(smoothed, [index[o.frame] for o in observations], history_len=history, cfg=cfg)
    for o in observations:
        o.beliefs["fg_offline"] = beliefs[index[o.frame]]
    return timing["smoother"][0]


def perceived_run(traj, obstacles, robot_id: int, frames, surfaces, *, cfg: Config, rng, fg: bool, offline: bool):
    """One simulated robot run through the robot side, as a method needs it: Vanilla-MOT, plus the
    factor-graph tracker when ``fg`` (and ``graph.fg_tracker``), plus the offline smoother over every
    scan of the run when ``offline`` (its tracks as the belief ``"fg_offline"``,
    :func:`attach_offline_beliefs`). ``surfaces``: the tie surfaces of those trackers (None when
    neither runs).

    Returns:
        (the frames in ``frames``: a list when ``offline``, else a lazy iterator; the perception
        log; the tie-history length in scans; the smoother's ms per scan, 0 without it).
    """
    from socialfg.pipeline import RobotPipeline
    from socialfg.simulation import history_len, robot_frames, sample_period_s

    extra = {}
    if fg and cfg.graph.fg_tracker:
        from socialfg.graph.tracker import GraphTracker

        extra["fg"] = GraphTracker.from_config(cfg, surfaces)
    history = history_len(cfg, sample_period_s(traj))
    robot = RobotPipeline(cfg, history_len=history, trackers=extra, record=offline)
    plog = PerceptionLog()
    observations = robot_frames(traj, obstacles, robot_id, cfg=cfg, rng=rng, frame_filter=frames, on_frame=plog,
                                pipeline=robot)
    smoother_ms = 0.0
    if offline:  # hindsight: every scan of the run first, then the frames
        observations = list(observations)
        smoother_ms = attach_offline_beliefs(observations, robot, plog, surfaces, cfg=cfg, history=history)
    return observations, plog, history, smoother_ms
