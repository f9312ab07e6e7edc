"""The public entry points behind the CLI: smooth a recording (a bag or a simulated robot), export a
simulated robot as bags. Each wires a source -> the robot pipeline -> the writers of
:mod:`socialfg.io.writers`; ``socialfg/cli.py`` only parses arguments and calls these.
"""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from socialfg.api_scenes import (  # noqa: F401
    evaluate_dataset,
    impute_at,
    learn_on_training_split,
    learn_ties,
    occlusion_severity,
    run_rngs,
)
from socialfg.config import Config, to_dict
from socialfg.errors import InputError
from socialfg.evaluation.executor import Backend  # noqa: F401  (re-exported: where robots run)
from socialfg.evaluation.sweep import load_spec, run_sweep  # noqa: F401  (re-exported)
from socialfg.io.outdir import prepare_out  # noqa: F401  (re-exported)
from socialfg.io.writers import (
    write_csv,
    write_hypotheses,
    write_json,
    write_occupancy,
    write_tracks,
)
from socialfg.pipeline.recording import (
    Progress,
    RecordingEstimate,
    _no_progress,
    run_recording,
)
from socialfg.types import Obstacles, Scene, SocialModel, TrackStatus

DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "default.npz"
ANIMATION_FORMATS = ("gif", "mp4", "none")


def load_model(path: str | Path | None = None) -> SocialModel:
    """The social model at ``path`` (made by ``socialfg ties``), or the one shipped with the package
    (learned from every bundled recording; its provenance says which)."""
    p = Path(path) if path is not None else DEFAULT_MODEL
    if not p.exists():
        raise InputError(f"--ties: no such file {p}" if path is not None else
                         f"the default social model {p} is missing (reinstall socialfg or pass --ties)")
    return SocialModel.load(p)


def recording_config(cfg: Config, geometry) -> Config:
    """``cfg`` with the sensing limits of a recording's scans (the blind-spot rule reads them)."""
    from socialfg.config import ConfigError, check_config

    fov = np.rad2deg(geometry.n_rays * geometry.angle_increment)
    out = replace(cfg, sensing=replace(cfg.sensing, n_rays=int(geometry.n_rays), fov_deg=float(min(fov, 360.0)),
                                       range_min_m=float(geometry.range_min),
                                       range_max_m=float(geometry.range_max)))
    try:
        return check_config(out)
    except ConfigError as exc:  # the bag's LaserScan header is what is wrong
        raise InputError(f"the scans' geometry (LaserScan header: range_min {geometry.range_min}, range_max "
                         f"{geometry.range_max}, {geometry.n_rays} rays) is unusable: {exc}") from exc


def _frames_for_animation(rec, est: RecordingEstimate, truth=None):
    from socialfg.plotting.animation import AnimationFrame

    where = {int(j): k for k, j in enumerate(est.imputed.tolist())}
    tracks = est.tracks[est.primary]
    out = []
    for i, scan in enumerate(rec.scans):
        k = where.get(i)
        tr = tracks[i]
        hyp = est.hypotheses[k][0].pos if k is not None and est.hypotheses[k] else np.zeros((0, 2))
        out.append(AnimationFrame(t=float(scan.t), robot_pose=np.asarray(scan.pose), scan_points=scan.points(),
                                  track_pos=tr.pos, track_id=tr.track_id, track_state=tr.status,
                                  occupancy=est.occupancy[k] if k is not None else None, imputed_pos=hyp,
                                  gt_pos=truth.pos[i] if truth is not None else None))
    return out


def _track_scores(est: RecordingEstimate, truth, *, range_max_m: float) -> dict[str, Any]:
    """MOTA, IDF1, HOTA of each tracker against everybody within sensor range (simulated robots)."""
    from socialfg.tracking.metrics import MotScorer

    out = {}
    for name, per_scan in est.tracks.items():
        m = MotScorer(hota=True)
        for k, tr in enumerate(per_scan):
            near = np.linalg.norm(truth.pos[k] - est.poses[k, :2], axis=1) <= range_max_m
            m.add_frame(truth.ids[k][near], truth.pos[k][near], tr.track_id, tr.pos)
        out[name] = m.summary()
    return out


def _real_scan_scores(rec, est: RecordingEstimate, annotated) -> dict[str, Any]:
    """Detections and each tracker's tracks against the annotated person
    (:mod:`socialfg.evaluation.real_scans`), on the scans of ``rec`` whose header stamps the
    annotated bag holds; the annotation (laser frame) is put in the world with each scan's pose."""
    from socialfg.evaluation.real_scans import AnnotatedScans, matched_scans, score_positions
    from socialfg.io.bag_read import se2_compose

    ks, idx = matched_scans(annotated, rec.scans)
    if not len(ks):
        raise InputError(f"--annotations: none of the {len(annotated)} annotated scans has a stamp of "
                         f"{rec.source} (is it the same recording?)")
    poses = np.array([rec.scans[i].pose for i in idx])
    person = se2_compose(poses, np.c_[annotated.person[ks], np.zeros(len(ks))])[:, :2]
    # scored in the world frame; the annotated region is a laser-frame notion, so it is not reported here
    sub = AnnotatedScans(annotated.name, [rec.scans[i] for i in idx], annotated.stamp_ns[ks],
                         [annotated.legs[k] for k in ks], np.asarray(person), (-180.0, 180.0))
    out: dict[str, Any] = {"annotated": annotated.name, "scans_scored": int(len(idx))}
    out["detector"] = {k: v for k, v in score_positions(sub, [est.detections[i].pos for i in idx]).as_dict().items()
                       if k != "other_in_sector_per_scan"}
    for name, per_scan in est.tracks.items():
        out[name] = {k: v for k, v in score_positions(sub, [per_scan[i].pos for i in idx]).as_dict().items()
                     if k != "other_in_sector_per_scan"}
    return out


def smooth_recording(rec, model: SocialModel, *, cfg: Config, out: str | Path, progress: Progress = _no_progress,
                     animation: str = "gif", truth=None, obstacles: Obstacles | None = None,
                     extra: dict[str, Any] | None = None, annotated=None) -> dict[str, Any]:
    """Smooth a :class:`~socialfg.io.bags.Recording` and write everything into ``out``.

    Writes ``tracks.parquet``/``tracks.txt`` (the imputation's tracks: offline smoothed unless
    ``smoothing.offline`` is false), ``tracks_online.parquet``/``.txt`` (the online factor-graph
    tracker), ``hypotheses.parquet``, ``occupancy.npz``, ``summary.json``, ``config.json`` and an
    animation (``animation.gif`` or ``.mp4``, or none) with ``animation_frame.png`` (the scan with
    the most bridged tracks).

    With ``annotated`` (:class:`~socialfg.evaluation.real_scans.AnnotatedScans` of the same
    recording), ``summary.json`` also holds ``real_scans``: recall of the annotated person and
    other detections / tracks per scan, for the detector and each tracker.

    Returns:
        The ``summary.json`` content.
    """
    if animation not in ANIMATION_FORMATS:
        raise InputError(f"--animation: expected one of {', '.join(ANIMATION_FORMATS)}, found {animation!r}")
    out = Path(out)
    cfg = recording_config(cfg, rec.geometry)
    t0 = time.perf_counter()
    est = run_recording(rec.scans, model, cfg=cfg, rng=run_rngs(cfg)[2], progress=progress, source=rec.source)
    wall = time.perf_counter() - t0
    written = write_tracks(out, est.tracks[est.primary], name="tracks")
    if est.primary != "fg":
        written += write_tracks(out, est.tracks["fg"], name="tracks_online")
    written.append(write_hypotheses(out / "hypotheses.parquet", est.imputed, est.t[est.imputed], est.hypotheses))
    written.append(write_occupancy(out / "occupancy.npz", est.imputed, est.t[est.imputed], est.occupancy))
    summary: dict[str, Any] = {
        "source": rec.source, "scan_topic": rec.scan_topic, "pose_source": rec.pose_source,
        "geometry": {k: getattr(rec.geometry, k) for k in ("angle_min", "angle_max", "angle_increment", "range_min",
                                                          "range_max", "n_rays", "frame_id")},
        "scans": len(rec.scans), "duration_s": float(est.t[-1] - est.t[0]), "imputed_scans": int(len(est.imputed)),
        "tracks_from": est.primary,
        "people_tracked": {n: int(len(np.unique(np.concatenate([tr.track_id for tr in v])))) if v else 0
                           for n, v in est.tracks.items()},
        "virtual_agents_per_hypothesis": float(np.mean([len(h) for hs in est.hypotheses for h in hs]))
        if any(est.hypotheses) else 0.0,
        "time_ms_per_scan": {k: float(np.median(v)) for k, v in est.timing_ms.items()},
        "wall_time_s": round(wall, 3), "seed": cfg.seed, "model": model.provenance, **(extra or {}),
    }
    if truth is not None:
        summary["tracking"] = _track_scores(est, truth, range_max_m=cfg.sensing.range_max_m)
    if annotated is not None:
        summary["real_scans"] = _real_scan_scores(rec, est, annotated)
    if animation != "none":
        from socialfg.plotting.animation import write_animation, write_frame_png

        frames = _frames_for_animation(rec, est, truth)
        fps = 1.0 / max(1e-3, float(np.median(np.diff(est.t)))) if len(est.t) > 1 else 10.0
        title = Path(rec.source).name
        written.append(write_animation(out / f"animation.{animation}", frames, fps=fps, obstacles=obstacles,
                                       title=title))
        bridged = [int(np.sum(f.track_state == TrackStatus.BRIDGED)) for f in frames]
        written.append(write_frame_png(out / "animation_frame.png", frames, index=int(np.argmax(bridged)),
                                       obstacles=obstacles, title=title))
    written.append(write_json(out / "config.json", {"seed": cfg.seed, "config": to_dict(cfg)}))
    written.append(write_json(out / "summary.json", summary))
    summary["written"] = [str(p) for p in written]
    return summary


def smooth_bag(bag: str | Path, *, scan_topic: str, odom_topic: str | None = None, use_tf: bool = False,
               model: SocialModel, cfg: Config, out: str | Path, progress: Progress = _no_progress,
               animation: str = "gif", max_scans: int | None = None, background: bool = True,
               annotations: str | Path | None = None) -> dict[str, Any]:
    """``socialfg smooth --bag``: read a ROS1/ROS2 bag, smooth it, write the results into ``out``.

    The learned detector defaults to the real-scan checkpoint (``drspaam_real.pt``, ``make
    detector``) unless ``detection.checkpoint`` names one; on a bag without a pose source (a
    stationary scanner) its memory is on (``detection.stationary_memory_alpha``). ``background`` (default on: a recorded
    bag is the real world) rejects detections on the
    recording's static returns and confirms tracks by motion (``[background]``). ``annotations``:
    an annotated bag of the same recording (``leg_tracker``'s ``*_extracted.bag``: LaserScans on
    ``/training_scan``, legs on ``/leg_cluster_positions``), scored into ``summary.json``."""
    from dataclasses import replace

    from socialfg.io.bags import read_bag

    annotated = None
    if annotations is not None:
        from socialfg.evaluation.real_scans import read_annotated_bag

        annotated = read_annotated_bag(annotations)
    cfg = replace(cfg, background=replace(cfg.background, enabled=bool(background)))
    if cfg.detection.detector == "learned" and not cfg.detection.checkpoint:
        from socialfg.detection.learned import REAL_CHECKPOINT

        if REAL_CHECKPOINT.is_file():  # recorded scans are the real world: the detector trained on real scans too
            cfg = replace(cfg, detection=replace(cfg.detection, checkpoint=str(REAL_CHECKPOINT)))
    rec = read_bag(bag, scan_topic=scan_topic, odom_topic=odom_topic, use_tf=use_tf, max_scans=max_scans)
    alpha = cfg.detection.stationary_memory_alpha
    if rec.pose_source == "none" and cfg.detection.detector == "learned" and alpha > 0:
        # a stationary scanner: consecutive scans' rays see the same place, the memory's assumption
        cfg = replace(cfg, detection=replace(cfg.detection, use_memory=True, memory_alpha=alpha))
    return smooth_recording(rec, model, cfg=cfg, out=out, progress=progress, animation=animation,
                            annotated=annotated)


def simulated_robot(scene: Scene, robot_id: int, *, cfg: Config, max_scans: int | None = None,
                    laser_offset=None):
    """The robot replacing ``robot_id`` in ``scene`` as a recording, with the crowd's ground truth
    (:func:`socialfg.simulation.recording.simulated_recording`)."""
    from socialfg.simulation.recording import simulated_recording

    traj = scene.trajectories
    if not np.any(traj.agent_id == robot_id):
        lo, hi = int(traj.agent_id.min()), int(traj.agent_id.max())
        raise InputError(f"robot id {robot_id} is not in {scene.path} (ids range {lo}..{hi})")
    r_sim = run_rngs(cfg)[1]
    return simulated_recording(traj, scene.obstacles, robot_id, cfg=cfg, rng=r_sim,
                               source=f"{Path(scene.path).name} robot {robot_id}", max_scans=max_scans,
                               laser_offset=laser_offset)


def smooth_dataset(scene: Scene, robot_id: int, *, model: SocialModel, cfg: Config, out: str | Path,
                   progress: Progress = _no_progress, animation: str = "gif",
                   max_scans: int | None = None) -> dict[str, Any]:
    """``socialfg smooth --data --robot-id``: the simulated robot's whole run, smoothed like a bag
    (the same scans a bag from ``export-bag`` holds), scored against the crowd (``tracking`` in
    the summary: MOTA, IDF1, HOTA of every tracker against the people within sensor range)."""
    rec, truth = simulated_robot(scene, robot_id, cfg=cfg, max_scans=max_scans)
    return smooth_recording(rec, model, cfg=cfg, out=out, progress=progress, animation=animation, truth=truth,
                            obstacles=scene.obstacles, extra={"dataset": scene.name, "robot_id": robot_id})


def export_bag(scene: Scene, robot_id: int, *, cfg: Config, out: str | Path, max_scans: int | None = None,
               laser_offset=None, no_return: str = "inf", overwrite: bool = True) -> list[Path]:
    """``socialfg export-bag``: the simulated robot's scans, odometry and /tf as a ROS1 bag
    (``robot_<id>.bag``) and a ROS2 mcap bag (``robot_<id>_ros2/``), plus its crowd's ground truth
    (``robot_<id>_truth.csv``: scan_index, t, frame, person_id, x, y, visible_frac)."""
    from socialfg.io.bags import write_bag

    rec, truth = simulated_robot(scene, robot_id, cfg=cfg, max_scans=max_scans, laser_offset=laser_offset)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt, name in (("ros1", f"robot_{robot_id}.bag"), ("ros2", f"robot_{robot_id}_ros2")):
        written.append(write_bag(out / name, scans=rec.scans, base_poses=rec.base_poses,
                                 laser_offset=rec.laser_offset, geometry=rec.geometry, fmt=fmt,
                                 laser_frame=rec.geometry.frame_id, no_return=no_return, overwrite=overwrite))
    tab = truth.table()
    tab["t"] = np.array([s.t for s in rec.scans])[tab["scan_index"]]
    columns = ["scan_index", "t", "frame", "person_id", "x", "y", "visible_frac"]
    rows = [dict(zip(columns, (v.item() for v in row))) for row in zip(*(tab[k] for k in columns))]
    written.append(write_csv(out / f"robot_{robot_id}_truth.csv", rows, columns))
    written.append(write_json(out / f"robot_{robot_id}.json", {
        "dataset": scene.name, "data_path": scene.path, "robot_id": robot_id, "scans": len(rec.scans),
        "scan_topic": "/scan", "odom_topic": "/odom", "seed": cfg.seed, "config": to_dict(cfg)}))
    return written


__all__ = ["Backend", "load_spec", "prepare_out", "run_sweep", "evaluate_dataset", "export_bag", "occlusion_severity", "impute_at", "learn_on_training_split", "learn_ties", "load_model",
           "recording_config", "run_rngs", "simulated_robot", "smooth_bag", "smooth_dataset", "smooth_recording"]


def train_detector_checkpoint(data: list[str | Path], *, cfg: Config, out: str | Path, real: str | Path | None = None,
                              init: str | Path | None = None, real_weight: float = 3.0,
                              real_person_weight: float = 10.0, command: str = "", temporal: bool = False,
                              progress: Progress = _no_progress) -> dict[str, Any]:
    """``socialfg train-detector``: train the learned detector and write its checkpoint.

    Simulated scans of the training split of each ``data`` file; with ``real`` (a folder of
    ``leg_tracker`` annotated bags) the points of its *training* bags
    (:data:`socialfg.evaluation.real_scans.TRAIN_BAGS`) join them; ``init`` starts from a checkpoint
    (fine-tuning); ``temporal`` trains a two-channel network over each scan and the previous one.
    The checkpoint's ``metrics`` record the data, the real bags, the split, the seed,
    the config hash and ``command``.

    Returns:
        The last epoch's metrics.
    """
    from socialfg.data import load_scene
    from socialfg.detection.learned import load_checkpoint
    from socialfg.detection.training import save_checkpoint, train_detector
    from socialfg.learning.model import code_version, config_hash

    scenes = [load_scene(Path(p), cfg=cfg.data) for p in data]
    start = load_checkpoint(init) if init is not None else None
    temporal = temporal or (start is not None and int(start["config"].get("in_channels", 1)) == 2)
    anns = []
    if real is not None:
        from socialfg.evaluation.real_scans import TRAIN_BAGS, read_annotated_bag, real_bag_paths

        bags = real_bag_paths(real)
        missing = [b for b in TRAIN_BAGS if b not in bags]
        if missing:
            raise InputError(f"--real {real}: no {', '.join(m + '_extracted.bag' for m in missing)} there")
        anns = [read_annotated_bag(bags[b]) for b in TRAIN_BAGS]
        if temporal:  # the real points need each annotated scan's previous scan
            from socialfg.evaluation.real_scans import FULL_BAG_TOPIC, with_previous_scans
            from socialfg.io.bags import read_bag

            anns = [with_previous_scans(a, read_bag(Path(real) / f"{a.name}.bag", scan_topic=FULL_BAG_TOPIC[a.name]).scans)
                    for a in anns]
    payload, history = train_detector(scenes, cfg=cfg, rng=np.random.default_rng(cfg.seed), progress=progress,
                                      real=anns, real_weight=real_weight, real_person_weight=real_person_weight,
                                      init=start, temporal=temporal)
    payload["metrics"].update(data=", ".join(str(p) for p in data), split=f"training split, first "
                              f"{cfg.data.train_fraction:.0%} of each recording",
                              init=str(init) if init is not None else "", command=command,
                              config_hash=config_hash(cfg), code_version=code_version())
    save_checkpoint(payload, out)
    return history[-1] if history else {}
