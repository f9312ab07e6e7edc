r"""Fast vectorised evaluation of an interpolating bicubic spline, cell by cell (issue 12).

Inside one knot cell a bicubic spline is a polynomial of degree 3 in each variable, so the 16
numbers :math:`f, f_x, f_y, f_{xy}` at the cell's four corners determine it exactly (bicubic
Hermite interpolation). :class:`BicubicTable` stores those polynomials for every cell, computed
once from scipy's spline, and evaluates any number of points with a handful of numpy operations,
where ``RectBivariateSpline.ev`` walks the B-spline recursion point by point in Fortran (about
1 µs a point, plus 15 µs a call). The table equals the spline to rounding (tests/factors).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RectBivariateSpline

# p(s) = [1, s, s^2, s^3] M [f(0), f(1), h f'(0), h f'(1)]^T: the cubic Hermite basis
_HERMITE = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [-3.0, 3.0, -2.0, -1.0], [2.0, -2.0, 1.0, 1.0]])


class BicubicTable:
    """Power-basis coefficients of a cubic ``RectBivariateSpline`` on each of its knot cells.

    Args:
        spline: a ``RectBivariateSpline`` with ``kx = ky = 3``.
    Attributes:
        bx, by: the cell edges (the spline's distinct knots), metres.
    """

    def __init__(self, spline: RectBivariateSpline) -> None:
        tx, ty, _ = spline.tck
        self.bx, self.by = np.unique(tx[3:-3]), np.unique(ty[3:-3])
        bx, by = self.bx, self.by
        f = spline(bx, by)
        fx = spline(bx, by, dx=1)
        fy = spline(bx, by, dy=1)
        fxy = spline(bx, by, dx=1, dy=1)
        hx, hy = np.diff(bx)[:, None], np.diff(by)[None, :]
        # Hermite data per cell, [i, j, a, b]: a over (f(x0), f(x1), hx f_x(x0), hx f_x(x1)), b likewise in y
        d = np.empty((len(bx) - 1, len(by) - 1, 4, 4))
        for a, (sx, dxk) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            for b, (sy, dyk) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
                src = (f, fy, fx, fxy)[dxk * 2 + dyk]
                val = src[sx:len(bx) - 1 + sx, sy:len(by) - 1 + sy]
                d[:, :, a, b] = val * (hx if dxk else 1.0) * (hy if dyk else 1.0)
        self._coef = np.einsum("pa,ijab,qb->ijpq", _HERMITE, d, _HERMITE)  # p(s, t) = sum c_pq s^p t^q
        self._hx, self._hy = np.diff(bx), np.diff(by)

    def _locate(self, x: NDArray, y: NDArray):
        i = np.clip(np.searchsorted(self.bx, x, side="right") - 1, 0, len(self.bx) - 2)
        j = np.clip(np.searchsorted(self.by, y, side="right") - 1, 0, len(self.by) - 2)
        s, t = (x - self.bx[i]) / self._hx[i], (y - self.by[j]) / self._hy[j]
        return self._coef[i, j], s, t, i, j

    @staticmethod
    def _horner_t(c: NDArray, t: NDArray) -> NDArray:
        """(m, 4): sum_q c_pq t^q for each p."""
        tt = t[:, None]
        return c[:, :, 0] + tt * (c[:, :, 1] + tt * (c[:, :, 2] + tt * c[:, :, 3]))

    def value(self, x: NDArray, y: NDArray) -> NDArray:
        """The spline at (m,) points (inside the knot box)."""
        c, s, t, _, _ = self._locate(x, y)
        ct = self._horner_t(c, t)
        return ct[:, 0] + s * (ct[:, 1] + s * (ct[:, 2] + s * ct[:, 3]))

    def value_and_gradient(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """The spline and its x and y derivatives at (m,) points (inside the knot box)."""
        c, s, t, i, j = self._locate(x, y)
        ct = self._horner_t(c, t)
        value = ct[:, 0] + s * (ct[:, 1] + s * (ct[:, 2] + s * ct[:, 3]))
        d_s = ct[:, 1] + s * (2.0 * ct[:, 2] + 3.0 * s * ct[:, 3])
        # d/dt: sum_p s^p (c_p1 + 2 c_p2 t + 3 c_p3 t^2)
        tt = t[:, None]
        dct = c[:, :, 1] + tt * (2.0 * c[:, :, 2] + 3.0 * tt * c[:, :, 3])
        d_t = dct[:, 0] + s * (dct[:, 1] + s * (dct[:, 2] + s * dct[:, 3]))
        return value, d_s / self._hx[i], d_t / self._hy[j]
