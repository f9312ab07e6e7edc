"""The Python LM loop against gtsam's own optimiser and marginals, on graphs of built-in factors."""
import gtsam
import numpy as np
import pytest

from socialfg.errors import ConvergenceError, InputError
from socialfg.graph.config import GraphConfig
from socialfg.graph.keys import u_key, x_key
from socialfg.graph.noise import detection_noise
from socialfg.graph.solve import levenberg_marquardt, marginal_covariances

TIGHT = GraphConfig(lm_max_iter=100, lm_tol=1e-12)


def gtsam_lm(graph, initial):
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    params.setRelativeErrorTol(1e-14)
    params.setAbsoluteErrorTol(1e-14)
    return gtsam.LevenbergMarquardtOptimizer(graph, initial, params).optimize()


def assert_same_poses(a, b, keys, atol):
    for key in keys:
        assert np.abs(a.atPose2(key).localCoordinates(b.atPose2(key))).max() < atol, key


def test_python_lm_reaches_gtsam_optimum(loop_graph):
    # Issue 4 required test: same optimum as gtsam's optimizer on a graph of built-in factors.
    graph, initial = loop_graph
    result = levenberg_marquardt(graph, initial, cfg=TIGHT)
    reference = gtsam_lm(graph, initial)
    assert result.converged
    assert result.error < 0.01 * graph.error(initial)  # the bad guess was really bad
    assert_same_poses(result.values, reference, graph.keyVector(), atol=1e-6)
    assert result.error == pytest.approx(graph.error(reference), rel=1e-9, abs=1e-12)
    assert initial.atPose2(x_key(0, 5)).x() != result.values.atPose2(x_key(0, 5)).x()  # input untouched


def test_given_ordering_and_default_cfg(loop_graph):
    graph, initial = loop_graph
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    result = levenberg_marquardt(graph, initial, cfg=GraphConfig(lm_max_iter=50), ordering=ordering)
    reference = gtsam_lm(graph, initial)
    assert result.converged and result.iterations <= 50
    assert_same_poses(result.values, reference, graph.keyVector(), atol=1e-4)


def test_iteration_limit_reports_not_converged(loop_graph):
    graph, initial = loop_graph
    result = levenberg_marquardt(graph, initial, cfg=GraphConfig(lm_max_iter=1))
    assert result.iterations == 1 and not result.converged
    assert result.error < graph.error(initial)


def _point_priors(model, outlier):
    rng = np.random.default_rng(7)
    inliers = rng.normal(0.0, 0.15, size=(10, 2))
    graph = gtsam.NonlinearFactorGraph()
    for z in [*inliers, outlier]:
        graph.add(gtsam.PriorFactorPoint2(u_key(0, 0), z, model))
    initial = gtsam.Values()
    initial.insert(u_key(0, 0), np.array([2.0, -1.0]))
    return graph, initial, inliers.mean(axis=0)


@pytest.mark.parametrize("robust", ["huber", "cauchy"])
def test_robust_prior_down_weights_outlier(robust):
    outlier = np.array([5.0, 5.0])
    cfg = GraphConfig(robust=robust, lm_max_iter=100, lm_tol=1e-12)
    graph, initial, inlier_mean = _point_priors(detection_noise(cfg), outlier)
    plain, _, _ = _point_priors(detection_noise(GraphConfig(robust="none")), outlier)
    robust_est = levenberg_marquardt(graph, initial, cfg=cfg).values.atPoint2(u_key(0, 0))
    plain_est = levenberg_marquardt(plain, initial, cfg=cfg).values.atPoint2(u_key(0, 0))
    # least squares is pulled ~ 5/11 * 7 m / 7 ≈ 0.45 m per axis; the robust estimate barely moves
    assert np.linalg.norm(plain_est - inlier_mean) > 0.5
    assert np.linalg.norm(robust_est - inlier_mean) < 0.1
    np.testing.assert_allclose(robust_est, gtsam_lm(graph, initial).atPoint2(u_key(0, 0)), atol=1e-6)


def test_marginals_equal_gtsam(loop_graph):
    graph, initial = loop_graph
    values = levenberg_marquardt(graph, initial, cfg=TIGHT).values
    keys = [x_key(0, 0), x_key(0, 9), x_key(0, 19)]
    covs = marginal_covariances(graph, values, keys)
    reference = gtsam.Marginals(graph, values)
    for key in keys:
        assert covs[key].shape == (3, 3)
        np.testing.assert_allclose(covs[key], reference.marginalCovariance(key), rtol=1e-10, atol=1e-14)
    assert covs[x_key(0, 9)][0, 0] > covs[x_key(0, 0)][0, 0]  # uncertainty grows away from the prior


def test_marginals_singular_raises():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.BetweenFactorPoint2(u_key(0, 0), u_key(1, 0), np.zeros(2), gtsam.noiseModel.Unit.Create(2)))
    values = gtsam.Values()
    values.insert(u_key(0, 0), np.zeros(2))
    values.insert(u_key(1, 0), np.ones(2))
    with pytest.raises(ConvergenceError, match="singular"):
        marginal_covariances(graph, values, [u_key(0, 0)])


def test_damping_solves_underconstrained_graph():
    # a gauge freedom: LM's damping keeps every linear solve well posed
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.BetweenFactorPoint2(u_key(0, 0), u_key(1, 0), np.array([1.0, 0.0]), gtsam.noiseModel.Unit.Create(2)))
    values = gtsam.Values()
    values.insert(u_key(0, 0), np.zeros(2))
    values.insert(u_key(1, 0), np.array([3.0, 2.0]))
    result = levenberg_marquardt(graph, values, cfg=TIGHT)
    assert result.converged and result.error < 1e-12


def test_missing_initial_value_raises(loop_graph):
    graph, initial = loop_graph
    partial = gtsam.Values()
    partial.insert(x_key(0, 0), gtsam.Pose2())
    with pytest.raises(InputError, match="x\\[agent=0,k=1\\]"):
        levenberg_marquardt(graph, partial, cfg=TIGHT)


def test_extra_values_are_carried(loop_graph):
    graph, initial = loop_graph
    extra = gtsam.Values(initial)
    extra.insert(u_key(5, 0), np.array([1.0, 2.0]))
    result = levenberg_marquardt(graph, extra, cfg=TIGHT)
    np.testing.assert_array_equal(result.values.atPoint2(u_key(5, 0)), [1.0, 2.0])


def test_empty_graph():
    result = levenberg_marquardt(gtsam.NonlinearFactorGraph(), gtsam.Values(), cfg=TIGHT)
    assert result.converged and result.iterations == 0 and result.error == 0.0
