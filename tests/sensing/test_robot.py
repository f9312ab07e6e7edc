"""Tests for socialfg.sensing.robot."""
import numpy as np
import pytest

from socialfg.config import SensingConfig
from socialfg.errors import InputError
from socialfg.sensing import crowd_without, robot_path, smooth_velocity
from socialfg.sensing.robot import lagged_path
from socialfg.types import Trajectories

CFG = SensingConfig()
FPS = 10.0


def _table(vel_1, extra_id=2):
    """Agent 1 with the given velocities (integrated), agent ``extra_id`` standing still."""
    n = len(vel_1)
    pos_1 = np.cumsum(vel_1, axis=0) / FPS
    frame = np.repeat(np.arange(n), 2)
    ids = np.tile([1, extra_id], n)
    pos = np.zeros((2 * n, 2))
    vel = np.zeros((2 * n, 2))
    pos[0::2], vel[0::2] = pos_1, vel_1
    pos[1::2] = [5.0, 5.0]
    return Trajectories(frame, frame / FPS, ids, pos, vel, FPS, "test table")


def test_heading_follows_velocity():
    vel = np.vstack([np.tile([1.0, 0.0], (30, 1)), np.tile([0.0, 1.0], (30, 1))])
    path = robot_path(_table(vel), 1, cfg=CFG)
    assert path.replaced_id == 1 and len(path.t) == 60
    np.testing.assert_allclose(path.heading[:25], 0.0, atol=1e-12)
    np.testing.assert_allclose(path.heading[35:], np.pi / 2, atol=1e-12)
    assert 0.0 < path.heading[30] < np.pi / 2  # smoothed through the turn
    np.testing.assert_array_equal(path.vel, vel)


def test_heading_held_when_stopping():
    vel = np.vstack([np.tile([0.0, 1.0], (30, 1)), np.zeros((30, 2))])
    path = robot_path(_table(vel), 1, cfg=CFG)
    np.testing.assert_allclose(path.heading[40:], np.pi / 2, atol=1e-12)


def test_smoothing_uses_centred_window():
    t = np.arange(11) / FPS
    vel = np.zeros((11, 2))
    vel[5] = [11.0, 0.0]
    out = smooth_velocity(t, vel, window_s=0.2)  # rows within +-0.1 s: three rows
    np.testing.assert_allclose(out[4:7, 0], 11.0 / 3)
    assert out[3, 0] == 0.0 and out[7, 0] == 0.0
    np.testing.assert_allclose(smooth_velocity(t, vel, window_s=0.0), vel)


def test_unknown_id_raises():
    with pytest.raises(InputError, match=r"robot id 999 not in test table; ids range 1\.\.2"):
        robot_path(_table(np.ones((5, 2))), 999, cfg=CFG)


def test_crowd_without():
    traj = _table(np.ones((5, 2)))
    rest = crowd_without(traj, 1)
    assert len(rest) == 5 and set(rest.agent_id.tolist()) == {2}


def test_lagged_path_follows_half_a_second_behind():
    vel = np.tile([1.2, 0.0], (40, 1))  # 1.2 m/s along x, 10 rows per second
    path = robot_path(_table(vel), 1, cfg=CFG)
    lag = lagged_path(path, 0.5)
    assert lag.replaced_id == -1 and len(lag.t) == 35  # the first 0.5 s have nobody to follow yet
    np.testing.assert_array_equal(lag.frame, path.frame[5:])
    np.testing.assert_allclose(lag.pos, path.pos[:35])  # where the pedestrian was 0.5 s before
    np.testing.assert_allclose(lag.heading, path.heading[:35])
    # so the pedestrian walks 0.6 m ahead of the follower
    np.testing.assert_allclose(np.linalg.norm(path.pos[5:] - lag.pos, axis=1), 0.6, atol=1e-9)
    # a lag between recorded rows takes the latest row at or before t - lag
    np.testing.assert_allclose(lagged_path(path, 0.55).pos, path.pos[:34])
    with pytest.raises(ValueError, match="lag_s must be > 0"):
        lagged_path(path, 0.0)
