"""Kalman filter: known answers from hand-computed 1-D cases, exact CA extrapolation, batching."""
import numpy as np
import pytest
from scipy.integrate import quad_vec

from socialfg.errors import ConfigError, ShapeError
from socialfg.tracking.kalman import MotionModel, mahalanobis_sq, predict, update

CV, CA = MotionModel("cv"), MotionModel("ca")


def test_cv_predict_matches_hand_computed_1d_values():
    # x axis: p = 0, v = 1, P = I; dt = 0.5, q = 2.  By hand:
    #   p' = 0.5, P'_pp = 1 + 0.25 + 2 * 0.5^3 / 3, P'_pv = 0.5 + 2 * 0.5^2 / 2, P'_vv = 1 + 2 * 0.5
    x = np.array([[0.0, 0.0, 1.0, 0.0]])
    P = np.eye(4)[None]
    xp, Pp = predict(x, P, 0.5, model=CV, q=2.0)
    np.testing.assert_allclose(xp[0], [0.5, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(Pp[0][np.ix_([0, 2], [0, 2])],
                               [[1.25 + 1 / 12, 0.75], [0.75, 2.0]], rtol=1e-12)
    # y axis is the same model and independent of x
    np.testing.assert_allclose(Pp[0][np.ix_([1, 3], [1, 3])], Pp[0][np.ix_([0, 2], [0, 2])])
    assert Pp[0][0, 1] == 0 and Pp[0][0, 3] == 0


def test_update_matches_hand_computed_1d_values():
    # prior per axis: p = 1, v = 1, P = [[2, 1], [1, 1]]; z = 3, R = 1.  By hand:
    #   S = 3, K = (2/3, 1/3), p = 1 + 2/3 * 2, v = 1 + 1/3 * 2, P = [[2/3, 1/3], [1/3, 2/3]]
    x = np.array([[1.0, 1.0, 1.0, 1.0]])
    P1 = np.array([[2.0, 1.0], [1.0, 1.0]])
    P = np.kron(P1, np.eye(2))[None]
    xu, Pu, nu, S = update(x, P, np.array([[3.0, 3.0]]), np.eye(2))
    np.testing.assert_allclose(xu[0], [7 / 3, 7 / 3, 5 / 3, 5 / 3])
    np.testing.assert_allclose(Pu[0][np.ix_([0, 2], [0, 2])], [[2 / 3, 1 / 3], [1 / 3, 2 / 3]])
    np.testing.assert_allclose(nu, [[2.0, 2.0]])
    np.testing.assert_allclose(S[0], 3 * np.eye(2))


@pytest.mark.parametrize("model", [CA, CV], ids=["ca", "cv"])
def test_process_noise_equals_integral_of_continuous_model(model):
    # Q = q * int_0^dt F(s) G G^T F(s)^T ds with the white noise driving the last derivative.
    dt, q, n = 0.3, 1.7, model.ndim
    G = np.zeros((n, 2))
    G[-2:, :] = np.eye(2)
    Q_num, _ = quad_vec(lambda s: model.transition(s) @ G @ G.T @ model.transition(s).T, 0.0, dt)
    np.testing.assert_allclose(model.process_noise(dt, q), q * Q_num, rtol=1e-10, atol=1e-15)


def test_ca_without_noise_extrapolates_constant_acceleration_exactly():
    p0, v0, a = np.array([1.0, -2.0]), np.array([0.5, 1.0]), np.array([0.3, -0.4])
    x = np.concatenate([p0, v0, a])[None]
    P = np.eye(6)[None] * 1e-3
    t = 0.0
    for _ in range(37):
        x, P = predict(x, P, 0.1, model=CA, q=0.0)
        t += 0.1
    np.testing.assert_allclose(x[0, :2], p0 + v0 * t + 0.5 * a * t**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[0, 2:4], v0 + a * t, atol=1e-12)
    np.testing.assert_allclose(x[0, 4:], a, atol=1e-15)


def test_ca_filter_learns_the_acceleration_from_exact_positions():
    # Start knowing nothing about velocity and acceleration; exact measurements, no process noise.
    a, v0 = np.array([0.4, -0.2]), np.array([1.0, 0.5])
    x = np.zeros((1, 6))
    P = np.diag([1e-6, 1e-6, 4.0, 4.0, 4.0, 4.0])[None]
    R = np.eye(2) * 1e-10
    for k in range(1, 30):
        t = 0.1 * k
        x, P = predict(x, P, 0.1, model=CA, q=0.0)
        x, P, _, _ = update(x, P, (v0 * t + 0.5 * a * t**2)[None], R)
    np.testing.assert_allclose(x[0, 4:], a, atol=1e-4)
    np.testing.assert_allclose(x[0, 2:4], v0 + a * 2.9, atol=1e-4)


def test_batched_update_equals_one_track_at_a_time():
    rng = np.random.default_rng(0)
    k = 5
    A = rng.normal(size=(k, 6, 6))
    P = A @ np.swapaxes(A, 1, 2) + np.eye(6)
    x = rng.normal(size=(k, 6))
    z = rng.normal(size=(k, 2))
    R = np.diag([0.01, 0.02])
    xb, Pb, nub, Sb = update(x, P, z, R)
    for i in range(k):
        xi, Pi, nui, Si = update(x[i:i + 1], P[i:i + 1], z[i:i + 1], R)
        np.testing.assert_allclose(xb[i], xi[0])
        np.testing.assert_allclose(Pb[i], Pi[0])
    # posterior covariance stays symmetric and shrinks in position
    np.testing.assert_allclose(Pb, np.swapaxes(Pb, 1, 2))
    assert np.all(Pb[:, 0, 0] < P[:, 0, 0])


def test_mahalanobis_sq_known_values():
    S = np.array([np.diag([4.0, 1.0]), np.eye(2)])
    pred = np.array([[0.0, 0.0], [1.0, 1.0]])
    det = np.array([[2.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(mahalanobis_sq(pred, S, det), [[2.0, 1.25], [1.0, 0.0]])


def test_bad_model_and_shapes_raise():
    with pytest.raises(ConfigError, match="motion model"):
        MotionModel("jerk")
    with pytest.raises(ShapeError, match="predict"):
        predict(np.zeros((2, 4)), np.zeros((2, 4, 4)), 0.1, model=CA, q=1.0)
    with pytest.raises(ShapeError, match="update"):
        update(np.zeros((2, 6)), np.zeros((2, 6, 6)), np.zeros((3, 2)), np.eye(2))
