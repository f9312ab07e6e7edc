"""The simulated robot: it replays one recorded pedestrian, who leaves the crowd.

Paper §Real Crowd + Simulated Robot: "select one random pedestrian in the crowd and replace it by a
simulated robot. The robot traverses the same trajectory taken by the pedestrian."
"""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.errors import InputError
from socialfg.geometry import heading_from_velocity
from socialfg.types import RobotPath, Trajectories

log = logging.getLogger(__name__)


def smooth_velocity(t: NDArray, vel: NDArray, *, window_s: float) -> NDArray:
    """Centred moving average of one agent's velocity over a time window.

    Row ``i`` averages every row ``j`` with ``|t_j - t_i| <= window_s / 2`` (actual times, so gaps
    and uneven sampling are handled); near the ends the window is truncated, not padded.

    Args:
        t: (T,) float64, seconds, non-decreasing.
        vel: (T, 2) float64, m/s, world frame.
        window_s: full window width in seconds; ``<= 0`` returns ``vel`` unchanged.
    Returns:
        (T, 2) float64, m/s, world frame.
    """
    t = np.asarray(t, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    if window_s <= 0 or len(t) < 2:
        return vel.copy()
    half = 0.5 * window_s
    # A tiny slack so rows exactly half a window away are included despite float rounding.
    eps = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    lo = np.searchsorted(t, t - half - eps, side="left")
    hi = np.searchsorted(t, t + half + eps, side="right")
    csum = np.vstack([np.zeros((1, 2)), np.cumsum(vel, axis=0)])
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


def robot_path(traj: Trajectories, agent_id: int, *, cfg: SensingConfig) -> RobotPath:
    """The robot's path when it replaces pedestrian ``agent_id`` (paper §Real Crowd + Simulated Robot).

    Choice: the paper does not say how the robot's heading is obtained. A LiDAR mounted on a
    walking pedestrian's path should not swing with every tracking jitter, so the heading is the
    direction of the velocity smoothed by a centred moving average over ``cfg.heading_smoothing_s``,
    held at its last moving value while the smoothed speed is below ``cfg.still_speed_mps``
    (:func:`socialfg.geometry.heading_from_velocity`). ``vel`` keeps the recorded velocity.

    Args:
        traj: the trajectory table (world frame).
        agent_id: id of the pedestrian the robot replaces.
        cfg: sensing config (``heading_smoothing_s``, ``still_speed_mps``).
    Returns:
        RobotPath with one row per recorded row of that pedestrian, in time order.
    Raises:
        InputError: ``agent_id`` does not occur in ``traj``.
    """
    rows = np.flatnonzero(traj.agent_id == int(agent_id))
    if len(rows) == 0:
        ids = traj.agents
        where = traj.source or "the trajectory table"
        span = f"ids range {ids[0]}..{ids[-1]}" if len(ids) else "the table is empty"
        raise InputError(f"robot id {agent_id} not in {where}; {span}")
    # Rows are sorted by (frame, id), so one agent's rows are already in time order.
    t = traj.t[rows]
    vel = traj.vel[rows]
    smooth = smooth_velocity(t, vel, window_s=cfg.heading_smoothing_s)
    heading = heading_from_velocity(smooth, np.zeros(len(rows), dtype=np.int64),
                                    still_speed_mps=cfg.still_speed_mps, no_heading=0.0)
    return RobotPath(frame=traj.frame[rows], t=t, pos=traj.pos[rows], heading=heading, vel=vel,
                     replaced_id=int(agent_id))


def lagged_path(path: RobotPath, lag_s: float) -> RobotPath:
    """A robot following ``path``'s pedestrian on the same path, ``lag_s`` seconds behind.

    Row k of the result is at time ``t[k]`` (from ``t[0] + lag_s`` on) with the pose and velocity
    the pedestrian had at the latest recorded time <= ``t[k] - lag_s``. The pedestrian is *not*
    replaced (``replaced_id`` = -1): they stay in the crowd, walking ``lag_s`` x their speed ahead
    of the sensor, and the follower stays on ground someone walked (never inside a wall).

    Raises:
        ValueError: ``lag_s`` not positive.
    """
    if not lag_s > 0:
        raise ValueError(f"lagged_path: lag_s must be > 0, got {lag_s}")
    t = np.asarray(path.t, dtype=np.float64)
    later = np.flatnonzero(t >= t[0] + lag_s - 1e-9) if len(t) else np.zeros(0, dtype=np.int64)
    src = np.searchsorted(t, t[later] - lag_s + 1e-9, side="right") - 1
    return RobotPath(frame=path.frame[later], t=t[later], pos=path.pos[src], heading=path.heading[src],
                     vel=path.vel[src], replaced_id=-1)


def crowd_without(traj: Trajectories, agent_id: int) -> Trajectories:
    """The table without pedestrian ``agent_id`` (who became the robot); unknown ids drop nothing."""
    return traj.select(traj.agent_id != int(agent_id))
