"""Geometric helpers: headings from velocities (held while still; none for who never moves)."""
import numpy as np

from socialfg.geometry import heading_from_velocity, to_local, wrap_angle


def test_heading_held_while_still_and_back_filled_before_the_first_move():
    vel = np.array([[0.0, 0.0], [0.0, 1.0], [0.01, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    h = heading_from_velocity(vel, np.zeros(5, np.int64), still_speed_mps=0.1)
    np.testing.assert_allclose(h, [np.pi / 2, np.pi / 2, np.pi / 2, np.pi, np.pi])


def test_an_agent_that_never_moves_has_no_heading():
    """NaN by default (the tie stages read it as direction-free), the given value otherwise; the
    other agent's rows, interleaved, keep theirs."""
    vel = np.array([[0.0, 0.05], [1.0, 1.0], [0.02, 0.0], [1.0, 1.0]])
    aid = np.array([7, 3, 7, 3])
    h = heading_from_velocity(vel, aid, still_speed_mps=0.1)
    assert np.isnan(h[[0, 2]]).all()
    np.testing.assert_allclose(h[[1, 3]], np.pi / 4)
    h0 = heading_from_velocity(vel, aid, still_speed_mps=0.1, no_heading=0.0)
    np.testing.assert_array_equal(h0[[0, 2]], 0.0)
    np.testing.assert_allclose(h0[[1, 3]], np.pi / 4)


def test_to_local_and_wrap():
    np.testing.assert_allclose(to_local(np.array([[1.0, 2.0]]), np.array([1.0, 1.0]), np.pi / 2), [[1.0, 0.0]],
                               atol=1e-12)
    assert wrap_angle(np.array([-np.pi]))[0] == np.pi
