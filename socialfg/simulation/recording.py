"""A simulated robot's whole run as a recording: the same scans a bag of it would hold.

``socialfg smooth --data … --robot-id …`` and ``socialfg export-bag`` both start here, so that a
simulated robot smoothed directly and the same robot written to a bag and read back give the same
tracks: the scans are stored at a LaserScan's precision (float32 ranges and geometry, nanosecond
stamps) before anything reads them. The crowd's ground truth is kept apart (:class:`GroundTruth`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config
from socialfg.io.bags import Recording, ScanGeometry
from socialfg.sensing import person_visibility, robot_path, scan_frames
from socialfg.types import Obstacles, Scan, Trajectories

LASER_FRAME = "laser"


@dataclass(frozen=True)
class GroundTruth:
    """Everybody but the robot at each scan of a simulated recording (evaluation and export only).

    Attributes:
        frame: (T,) int64 recording frame of each scan.
        ids: T arrays (P_k,) int64; pos: T arrays (P_k, 2) metres world.
        visible_frac: T arrays (P_k,) the fraction of the rays subtended by each person's legs that
            hit them (0 when out of range or fully occluded).
    """

    frame: NDArray
    ids: list[NDArray]
    pos: list[NDArray]
    visible_frac: list[NDArray]

    def table(self) -> dict[str, NDArray]:
        """Columns ``scan_index``, ``frame``, ``person_id``, ``x``, ``y`` (one row per person and scan)."""
        n = np.array([len(i) for i in self.ids], dtype=np.int64)
        cat = lambda a, w: np.concatenate(a).reshape(-1, w) if len(a) else np.zeros((0, w))  # noqa: E731
        pos = cat(self.pos, 2)
        return {"scan_index": np.repeat(np.arange(len(n)), n), "frame": np.repeat(self.frame, n),
                "person_id": cat(self.ids, 1).reshape(-1).astype(np.int64), "x": pos[:, 0], "y": pos[:, 1],
                "visible_frac": cat(self.visible_frac, 1).reshape(-1)}


def laserscan_geometry(cfg: Config) -> ScanGeometry:
    """The simulated LiDAR (``cfg.sensing``) as a LaserScan states it, at float32 precision."""
    s = cfg.sensing
    fov = np.deg2rad(s.fov_deg)
    inc = np.float32(fov / s.n_rays)
    a0 = np.float32(-0.5 * fov)
    f = lambda v: float(np.float32(v))  # noqa: E731
    return ScanGeometry(f(a0), f(float(a0) + (s.n_rays - 1) * float(inc)), float(inc), f(s.range_min_m),
                        f(s.range_max_m), int(s.n_rays), LASER_FRAME)


def as_laserscan(scan: Scan, geometry: ScanGeometry) -> Scan:
    """``scan`` as a LaserScan message holds it: float32 ranges, angles from the float32 geometry,
    nanosecond stamp, no ground truth (``hit_agent`` = -1)."""
    r = np.asarray(scan.ranges, dtype=np.float32).astype(np.float64)
    r[~np.isfinite(r) | (r < geometry.range_min) | (r > geometry.range_max)] = np.inf
    t = float(round(scan.t * 1e9)) * 1e-9
    return Scan(t, scan.pose, geometry.angles(), r, np.full(len(r), -1, dtype=np.int64))


def simulated_recording(traj: Trajectories, obstacles: Obstacles, robot_id: int, *, cfg: Config,
                        rng: np.random.Generator, source: str = "", max_scans: int | None = None,
                        laser_offset: NDArray | None = None) -> tuple[Recording, GroundTruth]:
    """The robot replacing ``robot_id`` over its whole path, as a :class:`Recording` (odometry =
    the robot's true path, the laser at the robot's centre) and the crowd's ground truth.

    Args:
        traj, obstacles: the recording the robot is simulated in.
        robot_id: the pedestrian the robot replaces.
        cfg: configuration (``sensing``: LiDAR layout and noise).
        rng: the sensor noise (the same stream as :func:`socialfg.simulation.robot_frames`).
        source: names the recording (e.g. ``"uo-180-180-180.txt robot 176"``).
        max_scans: stop after this many scans (None = the whole path).
        laser_offset: (3,) the laser's pose in the robot's frame (x, y m; yaw rad); default at its
            centre. The scans are cast from the laser; the odometry is the robot's path.
    """
    from socialfg.io.bag_read import se2_compose, se2_inverse
    geometry = laserscan_geometry(cfg)
    sensing_rng, _ = rng.spawn(2)  # as robot_frames: sensing noise first, the oracle's second
    scans, frames, ids, pos, vis = [], [], [], [], []
    offset = np.zeros(3) if laser_offset is None else np.asarray(laser_offset, dtype=np.float64)
    path = robot_path(traj, robot_id, cfg=cfg.sensing)
    if np.any(offset != 0):  # the robot path the laser follows
        laser = se2_compose(np.column_stack([path.pos, path.heading]), offset)
        path = replace(path, pos=laser[:, :2], heading=laser[:, 2])
    for sf in scan_frames(traj, obstacles, robot_id, cfg=cfg.sensing, rng=sensing_rng, path=path):
        if max_scans is not None and len(scans) >= max_scans:
            break
        scans.append(as_laserscan(sf.scan, geometry))
        frames.append(sf.frame)
        ids.append(sf.gt_id)
        pos.append(sf.gt_pos)
        vis.append(person_visibility(sf.scan, sf.circles, sf.owner, sf.gt_id, cfg=cfg.sensing)[0])
    laser_poses = np.array([s.pose for s in scans], dtype=np.float64).reshape(-1, 3)
    base = se2_compose(laser_poses, se2_inverse(offset)) if np.any(offset != 0) else laser_poses
    rec = Recording(source or f"{traj.source} robot {robot_id}", "/scan", geometry, scans, "odom", base, offset)
    return rec, GroundTruth(np.asarray(frames, dtype=np.int64), ids, pos, vis)
