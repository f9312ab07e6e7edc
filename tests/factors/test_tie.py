"""Tie factors: histogram surface (a) and max-mixture (b), Jacobians and known answers."""
import math

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import V, X

from socialfg.errors import InputError, ShapeError
from socialfg.factors import (
    Mixture,
    TieSurface,
    agent_frame_tie,
    central_difference,
    central_difference_args,
    fit_tie_mixture,
    make_mixture_tie_factor,
    make_tie_factor,
    mixture_tie_residual,
    tie_residual,
)
from socialfg.types import TieModel

R_EDGES = np.arange(0.0, 5.0001, 0.25)
T_EDGES = np.linspace(-np.pi, np.pi, 37)
N_POINTS = 24
RTOL, ATOL = 1e-5, 1e-6


def _random_model(seed: int = 0) -> TieModel:
    rng = np.random.default_rng(seed)
    return TieModel(R_EDGES, T_EDGES, rng.random((20, 36)), rng.random((20, 36)))


def _ahead_model() -> TieModel:
    """All strong mass in one bin centred 1 m straight ahead: r in [0.875, 1.125), theta in [-5, 5) deg."""
    r_edges = np.concatenate([[0.0], np.arange(0.875, 5.0, 0.25), [5.0]])
    t_edges = np.deg2rad(np.concatenate([[-180.0], np.arange(-175.0, 176.0, 10.0), [180.0]]))
    strong = np.zeros((len(r_edges) - 1, len(t_edges) - 1))
    ir = int(np.searchsorted(r_edges, 1.0, side="right") - 1)
    it = int(np.searchsorted(t_edges, 0.0, side="right") - 1)
    strong[ir, it] = 1.0
    m = TieModel(r_edges, t_edges, strong, np.ones_like(strong))
    return TieModel(r_edges, t_edges, strong / (strong * m.bin_areas()).sum(), np.ones_like(strong))


@pytest.fixture(scope="module")
def surfaces() -> dict[str, TieSurface]:
    model = _random_model()
    return {kind: TieSurface(model, kind) for kind in ("strong", "absent")}


def _random_points(seed: int, n: int = N_POINTS):
    """(xi, vi, xj) with |v| in [0.3, 2] m/s and j within 5.5 m of i (some beyond r_max)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        xi = rng.uniform(-5, 5, 2)
        speed, ang = rng.uniform(0.3, 2.0), rng.uniform(-np.pi, np.pi)
        vi = speed * np.array([np.cos(ang), np.sin(ang)])
        rr, aa = rng.uniform(0.2, 5.5), rng.uniform(-np.pi, np.pi)
        out.append((xi, vi, xi + rr * np.array([np.cos(aa), np.sin(aa)])))
    return out


def _values(xi, vi, xj) -> gtsam.Values:
    v = gtsam.Values()
    v.insert(X(0), xi)
    v.insert(V(0), vi)
    v.insert(X(1), xj)
    return v


# -- agent frame ---------------------------------------------------------------------------------

def test_agent_frame_is_the_rotation_by_the_heading_at_walking_speed():
    xi, vi, xj = np.array([1.0, 2.0]), np.array([0.0, 1.3]), np.array([1.0, 3.0])
    delta, *_ = agent_frame_tie(xi, vi, xj)
    np.testing.assert_allclose(delta, [1.0, 0.0], atol=1e-3)  # 1 m ahead of someone walking +y


@pytest.mark.parametrize("seed", [1, 2])
def test_agent_frame_jacobians(seed):
    for xi, vi, xj in _random_points(seed):
        _, d_xi, d_vi, d_xj = agent_frame_tie(xi, vi, xj)
        f = lambda a, b, c: agent_frame_tie(a, b, c)[0]  # noqa: E731
        for idx, ana in enumerate((d_xi, d_vi, d_xj)):
            np.testing.assert_allclose(ana, central_difference_args(f, (xi, vi, xj), idx), rtol=RTOL, atol=ATOL)


# -- (a) histogram surface -----------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["strong", "absent"])
def test_surface_nll_is_nonnegative_and_matches_the_pointwise_gradient(surfaces, kind):
    s = surfaces[kind]
    g = np.stack(np.meshgrid(np.linspace(-7, 7, 141), np.linspace(-7, 7, 141)), axis=-1)
    e = s.nll(g)
    assert e.min() > -1e-3 and e.min() < 1e-2  # c0 = max log p: min e ~ 0
    rng = np.random.default_rng(3)
    for d in rng.uniform(-7, 7, (N_POINTS, 2)):
        val, grad = s.nll_and_gradient(d)
        assert val == pytest.approx(float(s.nll(d)), abs=1e-12)
        num = central_difference(lambda x: s.nll(x), d)[0]
        np.testing.assert_allclose(grad, num, rtol=RTOL, atol=ATOL)


def test_surface_is_the_floor_bowl_beyond_the_raster(surfaces):
    s = surfaces["strong"]
    far = np.array([[9.0, 0.0], [0.0, -12.0]])
    e = s.nll(far)
    assert np.all(np.diff(s.nll(np.array([[6.0, 0.0], [7.0, 0.0], [9.0, 0.0]]))) > 0)  # pulls back in
    assert e[1] > e[0]


@pytest.mark.parametrize("kind", ["strong", "absent"])
def test_tie_residual_jacobians(surfaces, kind):
    s = surfaces[kind]
    for xi, vi, xj in _random_points(4):
        r, *jac = tie_residual(s, xi, vi, xj)
        assert r.shape == (1,) and all(j.shape == (1, 2) for j in jac)
        f = lambda a, b, c: tie_residual(s, a, b, c)[0]  # noqa: E731
        for idx, ana in enumerate(jac):
            np.testing.assert_allclose(ana, central_difference_args(f, (xi, vi, xj), idx), rtol=RTOL, atol=ATOL)


def test_tie_factor_error_is_the_nll_and_linearize_whitens_the_jacobians(surfaces):
    s = surfaces["strong"]
    sigma = 0.7
    factor = make_tie_factor(s, X(0), V(0), X(1), sigma=sigma)
    for xi, vi, xj in _random_points(5, n=20):
        values = _values(xi, vi, xj)
        r, j_xi, j_vi, j_xj = tie_residual(s, xi, vi, xj)
        np.testing.assert_allclose(factor.unwhitenedError(values), r, rtol=1e-12)
        delta, *_ = agent_frame_tie(xi, vi, xj)
        assert factor.error(values) == pytest.approx((float(s.nll(delta)) + 1e-2) / sigma**2, rel=1e-9)
        lin = factor.linearize(values)
        np.testing.assert_allclose(lin.getA(), np.hstack([j_xi, j_vi, j_xj]) / sigma, rtol=1e-12)
        np.testing.assert_allclose(lin.getb(), -r / sigma, rtol=1e-12)


def test_tie_residual_is_minimal_one_metre_ahead():
    s = TieSurface(_ahead_model(), "strong")
    xi, vi = np.array([2.0, 3.0]), np.array([0.0, 1.2])  # walking +y: 1 m ahead is (2, 4)
    xs, ys = np.meshgrid(np.linspace(-1, 5, 61), np.linspace(0, 7, 71))
    r = np.array([tie_residual(s, xi, vi, np.array([x, y]))[0][0] for x, y in zip(xs.ravel(), ys.ravel())])
    best = np.array([xs.ravel()[np.argmin(r)], ys.ravel()[np.argmin(r)]])
    assert np.hypot(*(best - [2.0, 4.0])) < 0.15


def test_tie_factor_moves_the_partner_to_the_mode():
    s = TieSurface(_ahead_model(), "strong")
    xi, vi = np.array([2.0, 3.0]), np.array([0.0, 1.2])
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPoint2(X(0), xi, gtsam.noiseModel.Isotropic.Sigma(2, 0.01)))
    graph.add(gtsam.PriorFactorPoint2(V(0), vi, gtsam.noiseModel.Isotropic.Sigma(2, 0.01)))
    graph.add(make_tie_factor(s, X(0), V(0), X(1)))
    initial = _values(xi, vi, np.array([2.4, 4.3]))  # within the smoothed bin's basin
    result = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams()).optimize()
    xj = result.atPoint2(X(1))
    delta, *_ = agent_frame_tie(result.atPoint2(X(0)), result.atPoint2(V(0)), xj)
    r, th = math.hypot(*delta), math.atan2(delta[1], delta[0])
    assert abs(r - 1.0) < 0.25 and abs(th) < np.deg2rad(10.0)  # within one bin of the mode
    assert graph.error(result) < graph.error(initial)


def test_surface_rejects_unknown_kind():
    with pytest.raises(InputError):
        TieSurface(_random_model(), "weak")


# -- (b) max-mixture -----------------------------------------------------------------------------

def _two_blobs(rng: np.random.Generator):
    a = rng.multivariate_normal([1.0, 0.0], [[0.04, 0.01], [0.01, 0.02]], 600)
    b = rng.multivariate_normal([-0.5, 1.5], [[0.09, 0.0], [0.0, 0.03]], 300)
    return np.concatenate([a, b])


def test_em_recovers_two_separated_gaussians():
    mix = fit_tie_mixture(_two_blobs(np.random.default_rng(6)), k=2, rng=np.random.default_rng(7))
    order = np.argsort(-mix.weights)
    np.testing.assert_allclose(mix.weights[order], [2 / 3, 1 / 3], atol=0.02)
    np.testing.assert_allclose(mix.means[order], [[1.0, 0.0], [-0.5, 1.5]], atol=0.05)
    np.testing.assert_allclose(mix.covs[order[0]], [[0.04, 0.01], [0.01, 0.02]], atol=0.01)
    np.testing.assert_allclose(mix.covs[order[1]], [[0.09, 0.0], [0.0, 0.03]], atol=0.02)


def test_em_rejects_bad_input():
    with pytest.raises(ShapeError):
        fit_tie_mixture(np.zeros((5, 3)), k=2, rng=np.random.default_rng(0))
    with pytest.raises(InputError):
        fit_tie_mixture(np.zeros((1, 2)), k=2, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def mixture() -> Mixture:
    return Mixture(np.array([0.5, 0.3, 0.2]), np.array([[1.0, 0.0], [-1.0, 0.5], [0.0, -2.0]]),
                   np.array([[[0.2, 0.05], [0.05, 0.1]], [[0.5, 0.0], [0.0, 0.3]], [[1.0, -0.2], [-0.2, 0.6]]]))


def test_mixture_residual_jacobians(mixture):
    for xi, vi, xj in _random_points(8):
        r, *jac = mixture_tie_residual(mixture, xi, vi, xj)
        assert r.shape == (3,) and all(j.shape == (3, 2) for j in jac)
        f = lambda a, b, c: mixture_tie_residual(mixture, a, b, c)[0]  # noqa: E731
        for idx, ana in enumerate(jac):
            np.testing.assert_allclose(ana, central_difference_args(f, (xi, vi, xj), idx), rtol=RTOL, atol=ATOL)


def test_mixture_factor_error_is_the_max_component_nll(mixture):
    factor = make_mixture_tie_factor(mixture, X(0), V(0), X(1))
    for xi, vi, xj in _random_points(9, n=20):
        values = _values(xi, vi, xj)
        delta, *_ = agent_frame_tie(xi, vi, xj)
        expected = -mixture.log_pdf(delta).max() - mixture.gamma.min()
        assert factor.error(values) == pytest.approx(expected, rel=1e-10)
        r, j_xi, j_vi, j_xj = mixture_tie_residual(mixture, xi, vi, xj)
        lin = factor.linearize(values)
        np.testing.assert_allclose(lin.getA(), np.hstack([j_xi, j_vi, j_xj]), rtol=1e-12)
        np.testing.assert_allclose(lin.getb(), -r, rtol=1e-12)


def test_mixture_factor_optimum_is_the_best_component_mean(mixture):
    xi, vi = np.zeros(2), np.array([1.0, 0.0])
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPoint2(X(0), xi, gtsam.noiseModel.Isotropic.Sigma(2, 0.01)))
    graph.add(gtsam.PriorFactorPoint2(V(0), vi, gtsam.noiseModel.Isotropic.Sigma(2, 0.01)))
    graph.add(make_mixture_tie_factor(mixture, X(0), V(0), X(1)))
    result = gtsam.LevenbergMarquardtOptimizer(graph, _values(xi, vi, np.array([0.8, 0.3])),
                                               gtsam.LevenbergMarquardtParams()).optimize()
    delta, *_ = agent_frame_tie(result.atPoint2(X(0)), result.atPoint2(V(0)), result.atPoint2(X(1)))
    np.testing.assert_allclose(delta, mixture.means[0], atol=1e-6)


def test_mixture_rejects_bad_parameters():
    with pytest.raises(InputError):
        Mixture(np.array([0.5, 0.6]), np.zeros((2, 2)), np.repeat(np.eye(2)[None], 2, axis=0))
    with pytest.raises(InputError):
        Mixture(np.array([1.0]), np.zeros((1, 2)), -np.eye(2)[None])
