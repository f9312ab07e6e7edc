"""The robot's scans along a recorded crowd: the one sensing-level scan generator.

Paper §Real Crowd + Simulated Robot: one pedestrian of a recording is replaced by the robot, which
follows their path and scans everybody else with the simulated LiDAR. The detector's training
(:mod:`socialfg.detection.training`), the simulated robots of the evaluation
(:mod:`socialfg.simulation`) and ``export-bag`` all take their scans from :func:`scan_frames`, so the
sensing chain (robot path -> leg circles -> ray casting with noise) exists once.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.geometry import heading_from_velocity
from socialfg.sensing.lidar import body_circles, simulate_scan
from socialfg.sensing.robot import robot_path
from socialfg.types import Obstacles, RobotPath, Scan, Trajectories


@dataclass(frozen=True, slots=True)
class ScanFrame:
    """One simulated scan and the crowd's ground truth at that frame.

    Attributes:
        k: index of the frame along the robot's path.
        frame: frame index of the recording.
        scan: the scan (its pose is the robot's, world frame).
        gt_id: (P,) int64 everybody but the robot; gt_pos: (P, 2) m world; gt_vel: (P, 2) m/s world.
        circles: (C, 3) leg or body circles (x, y, r metres, world); owner: (C,) int64 their agent ids.
    """

    k: int
    frame: int
    scan: Scan
    gt_id: NDArray
    gt_pos: NDArray
    gt_vel: NDArray
    circles: NDArray
    owner: NDArray


def scan_frames(traj: Trajectories, obstacles: Obstacles, robot_id: int, *, cfg: SensingConfig,
                rng: np.random.Generator, frames: NDArray | None = None,
                path: RobotPath | None = None) -> Iterator[ScanFrame]:
    """Simulate the robot's LiDAR at each frame of its path (or only at ``frames``), in time order.

    Args:
        traj: the full trajectory table (the robot's own rows are left out of the crowd).
        obstacles: static walls.
        robot_id: the pedestrian the robot replaces.
        cfg: sensing configuration (ray layout, body model, noise).
        rng: the sensor noise; consumed once per simulated scan, in time order.
        frames: (F,) int64 frames to simulate (None = every frame of the path); frames where the
            robot is absent are skipped.
        path: a precomputed robot path (else built from ``traj``).
    Yields:
        :class:`ScanFrame` per simulated frame.
    """
    path = path if path is not None else robot_path(traj, robot_id, cfg=cfg)
    wanted = None if frames is None else set(int(f) for f in frames)
    for k, frame in enumerate(path.frame.tolist()):
        if wanted is not None and frame not in wanted:
            continue
        sl = traj.frame_slice(frame)
        ids = traj.agent_id[sl]
        keep = ids != robot_id
        ids, pos, vel = ids[keep], traj.pos[sl][keep], traj.vel[sl][keep]
        heading = heading_from_velocity(vel, ids, still_speed_mps=cfg.still_speed_mps)
        t = float(path.t[k])
        pose = np.array([path.pos[k, 0], path.pos[k, 1], path.heading[k]])
        circles, owner = body_circles(pos, vel, heading, ids, t, cfg=cfg)
        scan = simulate_scan(pose, circles, owner, obstacles, t=t, cfg=cfg, rng=rng)
        yield ScanFrame(k, frame, scan, ids, pos, vel, circles, owner)
