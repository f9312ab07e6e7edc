"""The robot's scans along a recorded crowd: the one sensing-level scan generator.

Paper §Real Crowd + Simulated Robot: one pedestrian of a recording is replaced by the robot, which
follows their path and scans everybody else with the simulated LiDAR. The detector's training
(:mod:`socialfg.detection.training`), the simulated robots of the evaluation
(:mod:`socialfg.simulation`) and ``export-bag`` all take their scans from :func:`scan_frames`, so the
sensing chain (robot path -> leg circles -> ray casting with noise) exists once.
"""
from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.geometry import heading_from_velocity
from socialfg.sensing.clutter import ClutterLayout, clutter_layout
from socialfg.sensing.lidar import body_circles, simulate_scan
from socialfg.sensing.robot import robot_path
from socialfg.types import Obstacles, RobotPath, Scan, Trajectories

log = logging.getLogger(__name__)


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
                path: RobotPath | None = None, clutter: ClutterLayout | None = None) -> Iterator[ScanFrame]:
    """Simulate the robot's LiDAR at each frame of its path (or only at ``frames``), in time order.

    Clutter: an explicit ``clutter`` layout is cast in every scan; else, when
    ``cfg.clutter_per_100m2 > 0``, one layout is built per call from the whole table and the walls
    (:func:`~socialfg.sensing.clutter.clutter_layout`) with a generator spawned from ``rng``.
    Spawning does not advance ``rng``, so the scans' noise stream is the same with and without
    clutter (and with clutter off nothing is spawned at all).

    Args:
        traj: the full trajectory table (the robot's own rows are left out of the crowd).
        obstacles: static walls.
        robot_id: the pedestrian the robot replaces.
        cfg: sensing configuration (ray layout, body model, noise).
        rng: the sensor noise; consumed once per simulated scan, in time order.
        frames: (F,) int64 frames to simulate (None = every frame of the path); frames where the
            robot is absent are skipped.
        path: a precomputed robot path (else built from ``traj``).
        clutter: a fixed clutter layout (e.g. shared by several robots of one scene).
    Yields:
        :class:`ScanFrame` per simulated frame.
    """
    path = path if path is not None else robot_path(traj, robot_id, cfg=cfg)
    if clutter is None and cfg.clutter_per_100m2 > 0.0:
        clutter = clutter_layout(traj, obstacles, cfg=cfg, rng=_spawn(rng))
    wanted = None if frames is None else set(int(f) for f in frames)
    for k, frame in enumerate(path.frame.tolist()):
        if wanted is not None and frame not in wanted:
            continue
        sl = traj.frame_slice(frame)
        ids = traj.agent_id[sl]
        keep = ids != robot_id
        ids, pos, vel = ids[keep], traj.pos[sl][keep], traj.vel[sl][keep]
        heading = heading_from_velocity(vel, ids, still_speed_mps=cfg.still_speed_mps,
                                        no_heading=0.0)  # a body needs some orientation
        t = float(path.t[k])
        pose = np.array([path.pos[k, 0], path.pos[k, 1], path.heading[k]])
        circles, owner = body_circles(pos, vel, heading, ids, t, cfg=cfg)
        scan = simulate_scan(pose, circles, owner, obstacles, t=t, cfg=cfg, rng=rng, clutter=clutter)
        yield ScanFrame(k, frame, scan, ids, pos, vel, circles, owner)


def _spawn(rng: np.random.Generator) -> np.random.Generator:
    """An independent child generator that leaves ``rng``'s own stream where it is."""
    try:
        return rng.spawn(1)[0]
    except (TypeError, ValueError):  # a bit generator built without a SeedSequence: seed from a draw
        log.warning("scan_frames: rng cannot spawn; the clutter layout is seeded from one draw of it")
        return np.random.default_rng(int(rng.integers(2**63)))
