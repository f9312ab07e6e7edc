"""BicubicTable: the per-cell polynomials equal scipy's spline (values and gradients) to rounding,
and the tie surface's large batches (which use it) equal its scalar reference."""
import numpy as np
from scipy.interpolate import RectBivariateSpline

from socialfg.factors.bicubic import BicubicTable
from socialfg.factors.tie import TABLE_MIN_POINTS, TieSurface
from socialfg.types import TieModel


def test_table_equals_the_spline_on_uneven_nodes_and_edges():
    rng = np.random.default_rng(0)
    x = np.sort(rng.uniform(-5, 5, 40))
    y = np.sort(rng.uniform(-3, 4, 31))
    s = RectBivariateSpline(x, y, rng.normal(size=(40, 31)), kx=3, ky=3, s=0)
    tb = BicubicTable(s)
    q = np.concatenate([rng.uniform(x[0], x[-1], 500), x, [x[0], x[-1]]])
    r = np.concatenate([rng.uniform(y[0], y[-1], 500), rng.choice(y, 40), [y[-1], y[0]]])
    v, gx, gy = tb.value_and_gradient(q, r)
    scale = np.abs(s.ev(q, r)).max()
    np.testing.assert_allclose(v, s.ev(q, r), atol=1e-11 * scale)
    np.testing.assert_allclose(tb.value(q, r), v, atol=1e-12 * scale)
    np.testing.assert_allclose(gx, s.ev(q, r, dx=1), atol=1e-9 * scale)
    np.testing.assert_allclose(gy, s.ev(q, r, dy=1), atol=1e-9 * scale)


def test_tie_surface_batches_equal_the_scalar_reference():
    rng = np.random.default_rng(4)
    edges_r, edges_t = np.arange(0.0, 5.0001, 0.25), np.linspace(-np.pi, np.pi, 37)
    area = TieModel(edges_r, edges_t, np.ones((20, 36)), np.ones((20, 36))).bin_areas()
    m = rng.gamma(0.5, size=(20, 36))
    surf = TieSurface(TieModel(edges_r, edges_t, m / m.sum() / area, np.ones((20, 36)) / (np.pi * 25)), "strong")
    d = rng.uniform(-7, 7, (3 * TABLE_MIN_POINTS, 2))  # inside and beyond the raster
    e, g = surf.nll_and_gradients(d)
    np.testing.assert_allclose(surf.nll(d), e, rtol=1e-12, atol=1e-12)
    for k in range(0, len(d), 7):
        ek, gk = surf.nll_and_gradient(d[k])
        assert abs(e[k] - ek) <= 1e-10 * max(1.0, abs(ek))
        np.testing.assert_allclose(g[k], gk, rtol=1e-8, atol=1e-10)
