r"""Social-tie factors between two agents, paper §Social Ties (eq:social-tie).

A tie factor scores where agent j stands as seen by agent i,
:math:`\delta = R_i^\top (x_j - x_i)` (paper Eq. 1, eq:social-tie), against a learned tie
distribution :math:`p(\delta \mid \tau, \mathcal{H})`, strong or absent. Two implementations:

(a) :class:`TieSurface` / :func:`make_tie_factor`: the mean-one polar histogram of a
    :class:`~socialfg.types.TieModel`, smoothed into a C¹ surface, as a 1-D residual
    :math:`r = \sqrt{2\,(e(\delta) + c)}` with :math:`e = -\log(\tilde p + f) + c_0 \ge 0`;
(b) :class:`Mixture` / :func:`make_mixture_tie_factor`: a Gaussian mixture fitted to the tie
    samples (:func:`fit_tie_mixture`), used as a max-mixture (Olson & Agarwal 2013), 3-D residual.

Both set the gtsam error :math:`\tfrac12 \|r\|^2` to the tie's negative log-likelihood up to a
constant, so they weigh against Gaussian factors (whose error is also a NLL) as probabilities do.

Variables: ``Point2`` positions :math:`x_i, x_j` (metres, world frame) and the ``Point2`` velocity
:math:`v_i` (m/s, world frame).

Choice (heading): agent i's heading comes from its velocity variable, not a separate heading
variable, so the graph needs no extra variables or heading priors and motion factors keep the
heading consistent. The rotation is built from the regularised unit vector
:math:`\hat v = v / \sqrt{|v|^2 + \epsilon^2}` (:data:`HEADING_EPS_MPS`), which is smooth
everywhere. For :math:`|v| \gg \epsilon` it is the rotation by ``atan2(v_y, v_x)`` (scale error
:math:`\epsilon^2 / 2|v|^2`, 7e-4 at 1.3 m/s); for :math:`|v| \lesssim \epsilon` it shrinks
:math:`\delta` towards 0 and the tie loses its information. The graph builder should therefore tie
only agents that move (``ties.still_speed_mps``) or hold their heading by other means.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from functools import partial
from typing import Final

import gtsam
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RectBivariateSpline
from scipy.ndimage import gaussian_filter

from socialfg.errors import InputError, ShapeError
from socialfg.factors.bicubic import BicubicTable
from socialfg.ties.lookup import KINDS, mean_one_density
from socialfg.types import TieModel

logger = logging.getLogger(__name__)

HEADING_EPS_MPS: Final = 0.05  # regularisation of the heading normalisation, m/s
SURFACE_CELLS_PER_M: Final = 20  # raster nodes per metre (5 cm) of the spline
SURFACE_SMOOTH_M: Final = 0.1  # Gaussian pre-filter of the histogram raster (= imputation.sensor_sigma_m)
FLOOR_WEIGHT: Final = 1e-2  # weight of the broad Gaussian floor, on the mean-one scale
SQRT_OFFSET: Final = 1e-2  # c in r = sqrt(2 (e + c)): keeps r > 0 so dr/de stays finite
TABLE_MIN_POINTS: Final = 128  # batches this large use the per-cell polynomials (BicubicTable), smaller ones fitpack


# -- agent frame (paper Eq. 1) ------------------------------------------------------------------

def agent_frame_tie(xi: NDArray, vi: NDArray, xj: NDArray, *, eps_mps: float = HEADING_EPS_MPS
                    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    r"""Social tie in agent i's frame, paper Eq. 1 (eq:social-tie), and its Jacobians.

    :math:`\delta = M(v_i)^\top (x_j - x_i)` with :math:`M = [[c, -s], [s, c]]`,
    :math:`(c, s) = v_i / \sqrt{|v_i|^2 + \epsilon^2}` (see the module's heading choice).

    Args:
        xi, xj: (2,) float64, metres, world frame.
        vi: (2,) float64, m/s, world frame.
        eps_mps: heading regularisation, m/s.
    Returns:
        delta: (2,) float64, metres, agent i's frame (x forward, y left);
        D_xi, D_vi, D_xj: (2, 2) float64, d delta / d xi, d vi, d xj.
    """
    dx = xj[0] - xi[0]
    dy = xj[1] - xi[1]
    vx, vy = vi[0], vi[1]
    n2 = vx * vx + vy * vy + eps_mps * eps_mps
    n = math.sqrt(n2)
    c = vx / n
    s = vy / n
    delta = np.array([c * dx + s * dy, -s * dx + c * dy])
    d_xj = np.array([[c, s], [-s, c]])
    # d(c, s) / d(vx, vy) = (I - v v^T / n^2) / n
    n3 = n2 * n
    dc = np.array([1.0 / n - vx * vx / n3, -vx * vy / n3])
    ds = np.array([-vx * vy / n3, 1.0 / n - vy * vy / n3])
    d_vi = np.stack([dx * dc + dy * ds, -dx * ds + dy * dc])
    return delta, -d_xj, d_vi, d_xj


# -- (a) histogram tie factor --------------------------------------------------------------------

class TieSurface:
    r"""Smooth negative log-likelihood :math:`e(\delta)` of one tie kind, in agent i's frame.

    .. math::
        e(\delta) = -\log\big(\tilde p(\delta) + f(\delta)\big) + c_0,\qquad
        f(\delta) = w\, \pi r_{max}^2\, \mathcal{N}(\delta; 0, \sigma_f^2 I)

    where :math:`\tilde p` is the mean-one histogram (:func:`~socialfg.ties.lookup.mean_one_density`)
    and :math:`f` a broad Gaussian floor on the same (mean-one) scale, so that empty bins and the
    outside of the disk still pull :math:`\delta` back towards the data. :math:`c_0` is the maximum
    of :math:`\log(\tilde p + f)` over the raster, so :math:`e \ge 0` (up to the spline's
    interpolation error, far below :data:`SQRT_OFFSET`).

    Construction (once per model and kind):

    1. Cartesian raster in the agent frame, nodes every ``1 / cells_per_m`` (default 5 cm) on
       :math:`[-R, R]^2`, :math:`R = r_{max} + 4\sigma_s + 3` nodes; each node takes its polar bin's
       mean-one value inside the disk :math:`r < r_{max}`, 0 outside.
    2. Gaussian pre-filter of :math:`\sigma_s` = ``smooth_m`` (default 10 cm, the imputation's sensor
       sigma), so the bin edges become smooth and the spline does not ring.
    3. Interpolating bicubic spline (``RectBivariateSpline``, C²) of
       :math:`L = \log(1 + \tilde p / f)` on the raster; the floor's log is added analytically,
       :math:`e = c_0 - \log f - L`. Beyond the raster :math:`L = 0` exactly (it is 0 on the
       raster's outer band), so :math:`e` is the floor's quadratic bowl there.

    Choice: outside the disk :math:`\tilde p = 0` rather than the imputation's padding 1: a tie
    factor is only added for a pair with a tie (closer than :math:`r_{max}`), and given a tie the
    displacement density beyond :math:`r_{max}` is 0. Floor defaults: ``floor_weight`` 1e-2,
    ``floor_sigma_m`` = :math:`r_{max}`.

    Attributes:
        kind: ``"strong"`` or ``"absent"``.
        r_max_m: radius of the histogram disk, metres.
        half_width_m: R, half side of the raster, metres.
        c0: the offset :math:`c_0`.
        eps_mps: heading regularisation used by the factors built on this surface, m/s.
    """

    def __init__(self, model: TieModel, kind: str, *, cells_per_m: float = SURFACE_CELLS_PER_M,
                 smooth_m: float = SURFACE_SMOOTH_M, floor_weight: float = FLOOR_WEIGHT,
                 floor_sigma_m: float | None = None, eps_mps: float = HEADING_EPS_MPS) -> None:
        if kind not in KINDS:
            raise InputError(f"TieSurface: kind must be one of {KINDS}, found {kind!r}")
        if not (cells_per_m > 0 and smooth_m >= 0 and floor_weight > 0 and eps_mps > 0):
            raise InputError("TieSurface: cells_per_m, floor_weight, eps_mps must be > 0 and smooth_m >= 0, "
                             f"found {cells_per_m}, {floor_weight}, {eps_mps}, {smooth_m}")
        self.kind = kind
        self.r_max_m = float(model.r_max_m)
        self.eps_mps = float(eps_mps)
        sig_f = self.r_max_m if floor_sigma_m is None else float(floor_sigma_m)
        if not sig_f > 0:
            raise InputError(f"TieSurface: floor_sigma_m must be > 0, found {floor_sigma_m}")
        self._inv_two_sig2 = 1.0 / (2.0 * sig_f * sig_f)
        # log f(delta) = log_f0 - |delta|^2 / (2 sigma_f^2), f on the mean-one scale (x pi r_max^2)
        self._log_f0 = math.log(floor_weight * math.pi * self.r_max_m**2 / (2.0 * math.pi * sig_f**2))

        # 1. raster of the mean-one histogram, [ix, iy] = (x node, y node), agent frame
        h = 1.0 / cells_per_m
        n = int(math.ceil((self.r_max_m + 4.0 * smooth_m) * cells_per_m)) + 3
        nodes = np.arange(-n, n + 1) * h
        self.half_width_m = float(n * h)
        gx, gy = np.meshgrid(nodes, nodes, indexing="ij")
        r = np.hypot(gx, gy)
        th = np.arctan2(gy, gx)
        n_r, n_t = model.strong.shape
        ir = np.clip(np.searchsorted(model.r_edges, r, side="right") - 1, 0, n_r - 1)
        it = np.clip(np.searchsorted(model.theta_edges, th, side="right") - 1, 0, n_t - 1)
        p = np.where(r < self.r_max_m, mean_one_density(model, kind)[ir, it], 0.0)
        # 2. pre-filter (truncated at 4 sigma: exactly 0 on the outer band)
        if smooth_m > 0:
            p = gaussian_filter(p, sigma=smooth_m * cells_per_m, mode="constant", cval=0.0, truncate=4.0)
            p = np.maximum(p, 0.0)
        # 3. spline of L = log(1 + p / f)
        log_f = self._log_f0 - (gx * gx + gy * gy) * self._inv_two_sig2
        lg = np.log1p(p * np.exp(-log_f))
        self._spline = RectBivariateSpline(nodes, nodes, lg, kx=3, ky=3, s=0)
        # derivative splines, built once: ev(..., dx=1) would rebuild them at every call (~40 us)
        self._spline_dx = self._spline.partial_derivative(1, 0)
        self._spline_dy = self._spline.partial_derivative(0, 1)
        self._table_cache: BicubicTable | None = None
        # c0 = max log(p + f), on a raster twice as fine (the spline may peak between nodes)
        fine = np.arange(-2 * n, 2 * n + 1) * (h / 2)
        fx, fy = np.meshgrid(fine, fine, indexing="ij")
        lg_fine = self._spline.ev(fx.ravel(), fy.ravel())
        self.c0 = float(np.max(self._log_f0 - (fx.ravel() ** 2 + fy.ravel() ** 2) * self._inv_two_sig2
                               + lg_fine))
        logger.debug("TieSurface(%s): %d x %d nodes, R = %.2f m, c0 = %.3f", kind, 2 * n + 1, 2 * n + 1,
                     self.half_width_m, self.c0)

    def _table(self) -> BicubicTable:
        """The spline's per-cell polynomials, built at the first large batch (about 0.1 s)."""
        if self._table_cache is None:
            self._table_cache = BicubicTable(self._spline)
        return self._table_cache

    def nll(self, delta: NDArray) -> NDArray:
        r"""Vectorised :math:`e(\delta)`.

        Args:
            delta: (..., 2) float64, metres, agent i's frame.
        Returns:
            (...) float64, dimensionless, >= 0 (up to interpolation error).
        """
        d = np.asarray(delta, dtype=np.float64)
        x, y = d[..., 0], d[..., 1]
        inside = (np.abs(x) < self.half_width_m) & (np.abs(y) < self.half_width_m)
        lg = np.zeros(x.shape)
        if inside.any():
            xi, yi = x[inside], y[inside]
            lg[inside] = self._table().value(xi, yi) if xi.size >= TABLE_MIN_POINTS else self._spline.ev(xi, yi)
        return self.c0 - self._log_f0 + (x * x + y * y) * self._inv_two_sig2 - lg

    def nll_and_gradient(self, delta: NDArray) -> tuple[float, NDArray]:
        r""":math:`e(\delta)` and :math:`\partial e / \partial \delta` at one point.

        Args:
            delta: (2,) float64, metres, agent i's frame.
        Returns:
            e (float) and its gradient, (2,) float64, 1/m.
        """
        x, y = float(delta[0]), float(delta[1])
        e = self.c0 - self._log_f0 + (x * x + y * y) * self._inv_two_sig2
        gx = 2.0 * x * self._inv_two_sig2
        gy = 2.0 * y * self._inv_two_sig2
        if abs(x) < self.half_width_m and abs(y) < self.half_width_m:
            e -= float(self._spline.ev(x, y))
            gx -= float(self._spline_dx(x, y, grid=False))
            gy -= float(self._spline_dy(x, y, grid=False))
        return e, np.array([gx, gy])

    def nll_and_gradients(self, delta: NDArray) -> tuple[NDArray, NDArray]:
        r"""Vectorised :meth:`nll_and_gradient`: (m,) :math:`e` and (m, 2) gradients at (m, 2) points
        (the batched linearisation of :mod:`socialfg.graph.batched`)."""
        d = np.asarray(delta, dtype=np.float64).reshape(-1, 2)
        x, y = d[:, 0], d[:, 1]
        e = self.c0 - self._log_f0 + (x * x + y * y) * self._inv_two_sig2
        g = 2.0 * self._inv_two_sig2 * d
        inside = (np.abs(x) < self.half_width_m) & (np.abs(y) < self.half_width_m)
        if inside.any():
            xi, yi = x[inside], y[inside]
            if xi.size >= TABLE_MIN_POINTS:
                v, vx, vy = self._table().value_and_gradient(xi, yi)
            else:
                v, vx, vy = self._spline.ev(xi, yi), self._spline_dx(xi, yi, grid=False), self._spline_dy(xi, yi, grid=False)
            e[inside] -= v
            g[inside, 0] -= vx
            g[inside, 1] -= vy
        return e, g


def tie_residual(surface: TieSurface, xi: NDArray, vi: NDArray, xj: NDArray, *,
                 offset: float = SQRT_OFFSET) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    r"""Histogram tie residual :math:`r = \sqrt{2\,(e(\delta) + c)}` and its Jacobians.

    With unit noise the gtsam error is :math:`\tfrac12 r^2 = e + c`: the tie's negative
    log-likelihood. Chain rule: :math:`\partial r / \partial\theta = (1/r)\,
    \partial e/\partial\delta\; \partial\delta/\partial\theta`.

    Choice: the factor 2 (the issue sketches :math:`\sqrt{e + c}`) makes the error equal to the
    NLL rather than half of it, like a Gaussian factor's. ``offset`` c keeps :math:`r > 0` at the
    mode; ``e`` is clamped at 0 against the spline's tiny undershoot.

    Args:
        surface: the tie kind's :class:`TieSurface`.
        xi, xj: (2,) float64, metres, world frame.
        vi: (2,) float64, m/s, world frame.
        offset: c > 0.
    Returns:
        r: (1,) float64; J_xi, J_vi, J_xj: (1, 2) float64.
    """
    delta, d_xi, d_vi, d_xj = agent_frame_tie(xi, vi, xj, eps_mps=surface.eps_mps)
    e, g = surface.nll_and_gradient(delta)
    r = math.sqrt(2.0 * (max(e, 0.0) + offset))
    gr = (g / r)[None, :]
    return np.array([r]), gr @ d_xi, gr @ d_vi, gr @ d_xj


def agent_frame_ties(xi: NDArray, vi: NDArray, xj: NDArray, *, eps_mps: float = HEADING_EPS_MPS
                     ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Vectorised :func:`agent_frame_tie` over m pairs: (m, 2) inputs; returns delta (m, 2) and
    the Jacobians d delta / d xi, d vi, d xj, each (m, 2, 2)."""
    dx = xj[:, 0] - xi[:, 0]
    dy = xj[:, 1] - xi[:, 1]
    vx, vy = vi[:, 0], vi[:, 1]
    n2 = vx * vx + vy * vy + eps_mps * eps_mps
    n = np.sqrt(n2)
    c, s = vx / n, vy / n
    delta = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)
    d_xj = np.stack([np.stack([c, s], axis=1), np.stack([-s, c], axis=1)], axis=1)
    n3 = n2 * n
    dc = np.stack([1.0 / n - vx * vx / n3, -vx * vy / n3], axis=1)
    ds = np.stack([-vx * vy / n3, 1.0 / n - vy * vy / n3], axis=1)
    d_vi = np.stack([dx[:, None] * dc + dy[:, None] * ds, -dx[:, None] * ds + dy[:, None] * dc], axis=1)
    return delta, -d_xj, d_vi, d_xj


def tie_residuals(surface: TieSurface, xi: NDArray, vi: NDArray, xj: NDArray, *,
                  offset: float = SQRT_OFFSET) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Vectorised :func:`tie_residual` over m factors of one surface: (m, 2) inputs; returns r
    (m,) and the Jacobians dr / d xi, d vi, d xj, each (m, 2). The batched linearisation
    (:mod:`socialfg.graph.batched`) uses it; a test holds it to the scalar reference."""
    delta, d_xi, d_vi, d_xj = agent_frame_ties(xi, vi, xj, eps_mps=surface.eps_mps)
    e, g = surface.nll_and_gradients(delta)
    r = np.sqrt(2.0 * (np.maximum(e, 0.0) + offset))
    gr = g / r[:, None]
    return r, np.einsum("ma,mab->mb", gr, d_xi), np.einsum("ma,mab->mb", gr, d_vi), np.einsum("ma,mab->mb", gr, d_xj)


def tie_residual_values(surface: TieSurface, xi: NDArray, vi: NDArray, xj: NDArray, *,
                        offset: float = SQRT_OFFSET) -> NDArray:
    """(m,) residuals of :func:`tie_residuals` without the Jacobians (the error of a trial step)."""
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    n = np.sqrt(vi[:, 0] ** 2 + vi[:, 1] ** 2 + surface.eps_mps**2)
    c, s = vi[:, 0] / n, vi[:, 1] / n
    e = surface.nll(np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1))
    return np.sqrt(2.0 * (np.maximum(e, 0.0) + offset))


def _tie_error(surface: TieSurface, offset: float, this: gtsam.CustomFactor, values: gtsam.Values,
               jacobians: list[NDArray] | None) -> NDArray:
    """CustomFactor callback: keys (x_i, v_i, x_j)."""
    keys = this.keys()
    r, j_xi, j_vi, j_xj = tie_residual(surface, values.atPoint2(keys[0]), values.atPoint2(keys[1]),
                                       values.atPoint2(keys[2]), offset=offset)
    if jacobians is not None:
        jacobians[0] = j_xi
        jacobians[1] = j_vi
        jacobians[2] = j_xj
    return r


def make_tie_factor(surface: TieSurface, key_xi: int, key_vi: int, key_xj: int, *, sigma: float = 1.0,
                    offset: float = SQRT_OFFSET) -> gtsam.CustomFactor:
    """Histogram tie factor between agent i (position, velocity) and agent j (position).

    Args:
        surface: the :class:`TieSurface` of the tie kind (build once per model and kind).
        key_xi, key_vi: gtsam keys of agent i's ``Point2`` position (m) and velocity (m/s).
        key_xj: key of agent j's ``Point2`` position (m).
        sigma: isotropic sigma of the 1-D residual (dimensionless); the error is
            :math:`(e + c) / \\sigma^2`, so sigma > 1 tempers the tie.
        offset: c of :func:`tie_residual`.
    Returns:
        A ``gtsam.CustomFactor`` of dimension 1.
    """
    if not sigma > 0:
        raise InputError(f"make_tie_factor: sigma must be > 0, found {sigma}")
    noise = gtsam.noiseModel.Isotropic.Sigma(1, float(sigma))
    return gtsam.CustomFactor(noise, [key_xi, key_vi, key_xj], partial(_tie_error, surface, float(offset)))


# -- (b) max-mixture tie factor ------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Mixture:
    r"""A Gaussian mixture over tie displacements, agent i's frame.

    Attributes:
        weights: (K,) float64, positive, sum 1.
        means: (K, 2) float64, metres.
        covs: (K, 2, 2) float64, m², symmetric positive definite.
        whiten: (K, 2, 2) float64, 1/m, :math:`L_k^{-1}` with :math:`\Sigma_k = L_k L_k^\top`
            (derived).
        gamma: (K,) float64, :math:`-\log w_k + \tfrac12 \log\det(2\pi\Sigma_k)` (derived).
    """

    weights: NDArray
    means: NDArray
    covs: NDArray
    whiten: NDArray = field(init=False, repr=False, compare=False)
    gamma: NDArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w = np.ascontiguousarray(self.weights, dtype=np.float64).reshape(-1)
        k = len(w)
        mu = np.ascontiguousarray(self.means, dtype=np.float64)
        cov = np.ascontiguousarray(self.covs, dtype=np.float64)
        if k == 0 or mu.shape != (k, 2) or cov.shape != (k, 2, 2):
            raise ShapeError(f"Mixture: expected weights (K,), means (K, 2), covs (K, 2, 2), "
                             f"found {w.shape}, {mu.shape}, {cov.shape}")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))):
            raise ShapeError("Mixture: contains NaN or inf")
        if np.any(w <= 0) or abs(w.sum() - 1.0) > 1e-9:
            raise InputError(f"Mixture: weights must be positive and sum to 1, found {w}")
        try:
            chol = np.linalg.cholesky(0.5 * (cov + cov.transpose(0, 2, 1)))
        except np.linalg.LinAlgError as exc:
            raise InputError("Mixture: covariances must be positive definite") from exc
        whiten = np.linalg.inv(chol)
        gamma = -np.log(w) + np.log(2.0 * np.pi) + np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
        for name, arr in (("weights", w), ("means", mu), ("covs", cov), ("whiten", whiten), ("gamma", gamma)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def k(self) -> int:
        return len(self.weights)

    def log_pdf(self, delta: NDArray) -> NDArray:
        r"""(..., K) float64 :math:`\log(w_k \mathcal{N}(\delta; \mu_k, \Sigma_k))` at (..., 2) points."""
        d = np.asarray(delta, dtype=np.float64)[..., None, :] - self.means
        z = np.einsum("kab,...kb->...ka", self.whiten, d)
        return -0.5 * np.sum(z * z, axis=-1) - self.gamma


def fit_tie_mixture(delta: NDArray, *, k: int, rng: np.random.Generator, max_iter: int = 200,
                    tol: float = 1e-7, reg_m2: float = 1e-4) -> Mixture:
    r"""Gaussian mixture of tie samples by expectation-maximisation.

    Initialisation: k-means++ seeding of the means from ``rng`` (so well-separated clusters each
    get a component), covariances the sample covariance, equal weights. Stops when the mean
    log-likelihood improves by less than ``tol``.

    Choice: ``reg_m2`` (default 1 cm²) is added to every covariance's diagonal, which keeps a
    component from collapsing onto a few repeated samples; a component that loses all its
    responsibility is re-seeded at the worst-explained sample.

    Args:
        delta: (N, 2) float64, metres, first agent's frame; N >= k.
        k: number of components.
        rng: seeds the initialisation.
        max_iter: EM iterations at most.
        tol: convergence threshold on the mean log-likelihood (nats per sample).
        reg_m2: covariance regularisation, m².
    Returns:
        The fitted :class:`Mixture`.
    Raises:
        ShapeError: ``delta`` is not (N, 2) finite.
        InputError: ``k < 1`` or fewer than k samples.
    """
    x = np.asarray(delta, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2 or not np.all(np.isfinite(x)):
        raise ShapeError(f"fit_tie_mixture: expected finite delta (N, 2), found {x.shape}")
    n = len(x)
    if k < 1 or n < k:
        raise InputError(f"fit_tie_mixture: need k >= 1 and at least k samples, found k={k}, N={n}")
    reg = reg_m2 * np.eye(2)
    # k-means++ seeding
    means = np.empty((k, 2))
    means[0] = x[rng.integers(n)]
    d2 = np.sum((x - means[0]) ** 2, axis=1)
    for c in range(1, k):
        tot = d2.sum()
        idx = rng.choice(n, p=d2 / tot) if tot > 0 else rng.integers(n)
        means[c] = x[idx]
        d2 = np.minimum(d2, np.sum((x - means[c]) ** 2, axis=1))
    cov0 = np.cov(x.T) + reg if n > 1 else reg.copy()
    covs = np.repeat(cov0[None], k, axis=0)
    weights = np.full(k, 1.0 / k)
    prev = -np.inf
    gain = np.inf
    for it in range(max_iter):
        # E-step (log-sum-exp)
        logp = Mixture(weights, means, covs).log_pdf(x)  # (N, K)
        m = logp.max(axis=1, keepdims=True)
        ll_rows = m[:, 0] + np.log(np.sum(np.exp(logp - m), axis=1))
        ll = float(ll_rows.mean())
        resp = np.exp(logp - ll_rows[:, None])
        gain = ll - prev
        if gain < tol:
            break
        prev = ll
        # M-step
        nk = resp.sum(axis=0)
        for c in np.flatnonzero(nk < 1e-8):  # re-seed a dead component
            worst = int(np.argmin(ll_rows))
            resp[:, c] = 0.0
            resp[worst, c] = 1.0
            nk[c] = 1.0
        weights = nk / nk.sum()
        means = (resp.T @ x) / nk[:, None]
        d = x[:, None, :] - means[None]  # (N, K, 2)
        covs = np.einsum("nk,nka,nkb->kab", resp, d, d) / nk[:, None, None] + reg
    else:
        logger.info("fit_tie_mixture: EM stopped after %d iterations (last gain %.2e nats)", max_iter, gain)
    logger.debug("fit_tie_mixture: K=%d, N=%d, %d iterations, mean ll %.4f", k, n, it + 1, ll)
    return Mixture(weights, means, covs)


def mixture_tie_residual(mixture: Mixture, xi: NDArray, vi: NDArray, xj: NDArray, *,
                         eps_mps: float = HEADING_EPS_MPS) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    r"""Max-mixture tie residual (Olson & Agarwal 2013) and its Jacobians.

    The active component :math:`k^* = \arg\max_k w_k \mathcal{N}(\delta; \mu_k, \Sigma_k)` is
    chosen at every evaluation, and

    .. math::
        r = \begin{bmatrix} L_{k^*}^{-1} (\delta - \mu_{k^*}) \\ \sqrt{2(\gamma_{k^*} - \gamma_{min})}
            \end{bmatrix},\qquad
        \tfrac12 \|r\|^2 = -\log\big(w_{k^*} \mathcal{N}(\delta; \mu_{k^*}, \Sigma_{k^*})\big) - \gamma_{min}

    with :math:`\gamma_k = -\log w_k + \tfrac12\log\det(2\pi\Sigma_k)`. Choice: the
    normalisation constant goes into a third, constant residual entry (its Jacobian is 0), so the
    error compares components correctly (a broad or rare component costs more at its mean than a
    tight, frequent one) while staying a least-squares residual; subtracting :math:`\gamma_{min}`
    keeps the square root real. The residual is already whitened: the noise model is unit.
    The error is continuous across component switches (the max of the component log-densities),
    the Jacobian is not.

    Args:
        mixture: the fitted :class:`Mixture`.
        xi, xj: (2,) float64, metres, world frame.
        vi: (2,) float64, m/s, world frame.
        eps_mps: heading regularisation, m/s.
    Returns:
        r: (3,) float64; J_xi, J_vi, J_xj: (3, 2) float64.
    """
    delta, d_xi, d_vi, d_xj = agent_frame_tie(xi, vi, xj, eps_mps=eps_mps)
    z = np.matmul(mixture.whiten, (delta - mixture.means)[:, :, None])[:, :, 0]  # (K, 2)
    score = -0.5 * (z[:, 0] ** 2 + z[:, 1] ** 2) - mixture.gamma
    ks = int(np.argmax(score))
    r = np.empty(3)
    r[:2] = z[ks]
    r[2] = math.sqrt(2.0 * max(mixture.gamma[ks] - mixture.gamma.min(), 0.0))
    w = mixture.whiten[ks]
    j_xj = np.zeros((3, 2))
    j_xj[:2] = w @ d_xj
    j_vi = np.zeros((3, 2))
    j_vi[:2] = w @ d_vi
    return r, -j_xj, j_vi, j_xj  # d delta / d xi = -d delta / d xj


def _mixture_error(mixture: Mixture, eps_mps: float, this: gtsam.CustomFactor, values: gtsam.Values,
                   jacobians: list[NDArray] | None) -> NDArray:
    """CustomFactor callback: keys (x_i, v_i, x_j)."""
    keys = this.keys()
    r, j_xi, j_vi, j_xj = mixture_tie_residual(mixture, values.atPoint2(keys[0]), values.atPoint2(keys[1]),
                                               values.atPoint2(keys[2]), eps_mps=eps_mps)
    if jacobians is not None:
        jacobians[0] = j_xi
        jacobians[1] = j_vi
        jacobians[2] = j_xj
    return r


def make_mixture_tie_factor(mixture: Mixture, key_xi: int, key_vi: int, key_xj: int, *,
                            eps_mps: float = HEADING_EPS_MPS) -> gtsam.CustomFactor:
    """Max-mixture tie factor between agent i (position, velocity) and agent j (position).

    Args:
        mixture: the :class:`Mixture` of the tie kind (:func:`fit_tie_mixture`).
        key_xi, key_vi: gtsam keys of agent i's ``Point2`` position (m) and velocity (m/s).
        key_xj: key of agent j's ``Point2`` position (m).
        eps_mps: heading regularisation, m/s.
    Returns:
        A ``gtsam.CustomFactor`` of dimension 3 with a unit noise model (the residual is whitened).
    """
    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(3), [key_xi, key_vi, key_xj],
                              partial(_mixture_error, mixture, float(eps_mps)))
