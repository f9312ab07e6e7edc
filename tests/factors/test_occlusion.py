"""Occlusion factor: distance to the blind spot, Jacobians and known answers."""
import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import U

from socialfg.errors import InputError
from socialfg.factors import OcclusionSurface, central_difference, make_occlusion_factor, occlusion_residual
from socialfg.types import BlindSpotGrid, GridSpec

CPM = 8.0  # paper: 8 cells/m
RTOL, ATOL = 1e-5, 1e-6


def _half_plane_blind() -> BlindSpotGrid:
    """10 m x 10 m grid at (0, 0); unseen for x >= 6 m and in a 1 m square at (2..3, 2..3)."""
    grid = GridSpec(np.zeros(2), CPM, (80, 80))
    c = grid.centers()
    unseen = (c[..., 0] >= 6.0) | ((c[..., 0] > 2) & (c[..., 0] < 3) & (c[..., 1] > 2) & (c[..., 1] < 3))
    return BlindSpotGrid(grid, np.where(unseen, 1.0, 0.0), ~unseen)


@pytest.fixture(scope="module")
def surface() -> OcclusionSurface:
    return OcclusionSurface(_half_plane_blind())


def test_zero_in_unseen_cells(surface):
    blind = _half_plane_blind()
    c = blind.grid.centers()[blind.p_unseen >= 0.5]
    np.testing.assert_allclose(surface.distance(c), 0.0, atol=1e-9)
    for u in c[::50]:
        r, j = occlusion_residual(surface, u)
        assert abs(r[0]) < 1e-9


def test_grows_linearly_into_seen_free_space(surface):
    x = np.linspace(4.0, 5.5, 13)  # far from the square, left of the unseen half plane (edge at x = 6)
    d = surface.distance(np.stack([x, np.full_like(x, 8.0)], axis=1))
    np.testing.assert_allclose(d, 6.0 - x, atol=0.02)
    _, g = surface.distance_and_gradient(np.array([4.7, 8.0]))
    np.testing.assert_allclose(g, [-1.0, 0.0], atol=0.05)


def test_zero_beyond_the_grid(surface):
    for u in ([-3.0, 5.0], [5.0, 20.0], [50.0, -50.0]):
        r, j = occlusion_residual(surface, np.array(u))
        assert r[0] == 0.0 and np.all(j == 0.0)
    # the outside counts as unseen, so the penalty fades continuously towards the grid's edge
    assert surface.distance(np.array([0.05, 5.0])) < 0.1


def test_occlusion_residual_jacobians(surface):
    rng = np.random.default_rng(11)
    for u in rng.uniform(-0.2, 10.2, (30, 2)):
        for sigma in (1.0, 0.3):
            r, j = occlusion_residual(surface, u, sigma_m=sigma)
            assert r.shape == (1,) and j.shape == (1, 2)
            num = central_difference(lambda x: occlusion_residual(surface, x, sigma_m=sigma)[0], u)
            np.testing.assert_allclose(j, num, rtol=RTOL, atol=ATOL)


def test_occlusion_factor_through_gtsam(surface):
    sigma = 0.25
    factor = make_occlusion_factor(surface, U(3), sigma_m=sigma)
    rng = np.random.default_rng(12)
    for u in rng.uniform(0.0, 10.0, (20, 2)):
        values = gtsam.Values()
        values.insert(U(3), u)
        r, j = occlusion_residual(surface, u)
        np.testing.assert_allclose(factor.unwhitenedError(values), r, rtol=1e-12)
        assert factor.error(values) == pytest.approx(0.5 * (r[0] / sigma) ** 2, rel=1e-12, abs=1e-15)
        lin = factor.linearize(values)
        np.testing.assert_allclose(lin.getA(), j / sigma, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(lin.getb(), -r / sigma, rtol=1e-12, atol=1e-15)


def test_optimiser_pushes_a_virtual_agent_into_the_blind_spot(surface):
    graph = gtsam.NonlinearFactorGraph()
    graph.add(make_occlusion_factor(surface, U(0), sigma_m=0.1))
    graph.add(gtsam.PriorFactorPoint2(U(0), np.array([4.5, 8.0]), gtsam.noiseModel.Isotropic.Sigma(2, 2.0)))
    initial = gtsam.Values()
    initial.insert(U(0), np.array([4.5, 8.0]))
    result = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams()).optimize()
    assert surface.distance(result.atPoint2(U(0))) < 0.1


def test_rejects_bad_sigma(surface):
    with pytest.raises(InputError):
        make_occlusion_factor(surface, U(0), sigma_m=0.0)


def test_walkable_mask_moves_the_target_region_to_unseen_walkable_cells():
    """With a walkable mask the unseen half plane counts only where people walk (y < 5 m): an
    unseen but non-walkable point is as far as the nearest unseen walkable cell; the factor's
    Jacobian still matches central differences there."""
    blind = _half_plane_blind()
    walk = blind.grid.centers()[..., 1] < 5.0
    s = OcclusionSurface(blind, walkable=walk)
    assert s.distance(np.array([8.0, 2.0])) == pytest.approx(0.0, abs=1e-6)  # unseen and walkable
    assert s.distance(np.array([8.0, 7.0])) == pytest.approx(2.0, abs=0.1)  # unseen, 2 m from walkable
    u = np.array([7.0, 6.3])
    r, j = occlusion_residual(s, u)
    num = central_difference(lambda p: occlusion_residual(s, p)[0], u)
    np.testing.assert_allclose(j, num, rtol=1e-4, atol=1e-5)
    with pytest.raises(Exception, match="walkable mask"):
        OcclusionSurface(blind, walkable=walk[:10])
