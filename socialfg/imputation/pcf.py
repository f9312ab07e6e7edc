r"""The PCF baseline: point-pattern analysis and synthesis by pair correlation (paper §Baselines).

The paper's second baseline (``PCF``, paper §Performance Evaluation, list of baselines) follows
Öztireli & Gross (2012), *Analysis and Synthesis of Point Distributions based on Pair
Correlation*, ACM Trans. Graph. 31(6) (SIGGRAPH Asia): a target pair correlation function (PCF)
is extracted from the historical data :math:`\mathcal{H}` (here: the training split) and the
partially occluded crowd is completed by dart throwing, accepting or rejecting each new point by
how well the PCF of the completed pattern matches the target.

Steps (one function each):

1. :func:`radii`: the radii :math:`r = r_{min}, r_{min} + \Delta r, \dots, r_{max}` (config).
2. :func:`window_covariance`: the isotropised set covariance :math:`\bar\gamma_W(r)` of the
   observation window W (edge correction), by FFT autocorrelation of the window mask.
3. :func:`pcf_estimate`: the kernel estimator of Öztireli & Gross (their Eq. for :math:`\hat g`),
   with the window's set covariance in place of :math:`|W|` (translation edge correction).
4. :class:`PairSums`: the same estimator's unnormalised kernel sums, updated one point at a time
   (what synthesis evaluates per candidate).
5. :func:`learn_pcf`: the target PCF and the crowd density from the training split.
6. :func:`pcf_impute`: per hypothesis, dart throwing in the robot's unseen cells (plus an optional
   gradient refinement), returning :class:`~socialfg.types.Hypothesis` objects like
   :func:`socialfg.imputation.sampling.impute`.

Choices (the paper is silent on all of these):

* **Estimator.** With :math:`d_{ij} = |x_i - x_j|`, the 1-D Gaussian kernel
  :math:`k_\sigma(u) = e^{-u^2 / 2\sigma^2} / (\sigma\sqrt{2\pi})` and the density
  normalisation :math:`n(n-1)/|W|^2` (the unbiased estimate of :math:`\lambda^2`),

  .. math:: \hat g(r) = \frac{|W|^2}{n(n-1)} \sum_{i \ne j}
            \frac{k_\sigma(r - d_{ij})}{2\pi r\, \bar\gamma_W(r)},

  so a Poisson pattern gives :math:`g \equiv 1` (up to the kernel's truncation at d = 0, which
  lifts g by about 15 % at r = 0.2 m for sigma = 0.25 m and under 1 % for r >= 0.5 m; target
  and synthesis use the same estimator, so the bias cancels). Without edge correction
  :math:`\bar\gamma_W = |W|`. With n < 2 there is no pair and :math:`\hat g = 0`; where
  :math:`\bar\gamma_W(r) = 0` (no pair of window points is that far apart) :math:`\hat g = 0`.
* **Target.** The mean of :math:`\hat g` over every ``cfg.train_frame_stride``-th training frame
  with at least two people, the window being the walkable mask of all training positions
  (:func:`socialfg.imputation.walkable.walkable_map`), edge corrected.
* **How many points.** The *density* :math:`\lambda` (people per m² of walkable area, mean over
  the same frames) sets the count, not a count histogram: the robot's window is a disk of its own
  size, so counts from the training window would not transfer. The completed pattern in the
  robot's window W should hold :math:`N = \mathrm{round}(\lambda |W|)` people; the visible
  detections inside W are part of the pattern from the start (each counted once), so
  :math:`N_{add} = \max(0, N - n_{vis})`. Detections outside W are not part of the pattern.
* **Acceptance rule** (Öztireli & Gross's generalised dart throwing). Partial patterns are
  normalised with the *final* count N (not the current one), so that their PCF rises from 0
  towards the target as points are added: the kernel sums only grow. A candidate x is rejected
  when it would create an *excess* of pairs at some distance, i.e. kept only when

  .. math:: e(P \cup \{x\}) = \max_r \big(g_{P \cup \{x\}}(r) - g_{ref}(r)\big) \le \epsilon,
            \qquad g_{ref}(r) = \max\big(g_{target}(r),\, g_{V}(r)\big),

  where :math:`g_V` is the PCF of the visible detections alone (same normalisation). Justified:
  a missing pair can still be supplied by a later point, an excess never goes away, so only the
  excess can be judged on a partial pattern (a two-sided :math:`|g - g_{target}|` would reject
  everything early on). The visible detections are given, not chosen: where they already exceed
  the target, :math:`g_{ref} = g_V` measures only the excess the *added* points create, so the
  empty completion has error <= 0 and the rule is always satisfiable at the start. Candidates
  also need ``min_separation_m`` to every point (body exclusion, as in Alg. 1 sampling).
  After ``cfg.max_failures`` consecutive rejections :math:`\epsilon \mathrel{*}=`
  ``cfg.relax_factor`` (kept relaxed for the rest of the hypothesis); the loop stops after
  :math:`N_{add}` acceptances or ``cfg.max_darts`` candidates.
* **Candidates** are drawn uniformly among the unseen cells U of W (``p_unseen >= 0.5``, within
  ``r_nav_m`` of the robot, walkable if given), uniformly within the cell, so every added point
  lies in an unseen cell of W. They are drawn and evaluated in batches; each batch is scanned in
  order and the remaining candidates are updated after an acceptance, so the result equals the
  one-at-a-time algorithm on the same random stream.
* **Refinement** (``cfg.refine_steps > 0``, default off): gradient descent of
  :math:`\sum_r (g(r) - g_{target}(r))^2` (normalised with the actual final count) over the added
  points, analytic gradient, steps of at most ``sigma / 4`` with backtracking; a move that leaves
  U or breaks ``min_separation_m`` is undone for that point.
* **Outputs.** ``Hypothesis.pos`` holds only the added points; ``vel = 0``, ``community = -1``
  (the PCF knows no communities), ``cov = sensor_sigma_m^2 I`` and ``error`` =
  :math:`\max_r |g(r) - g_{target}(r)|` of the completed pattern (visible + added, normalised with
  its actual count). Hypothesis h uses the h-th child of ``rng.spawn(hypotheses)``.
* The target's radii and kernel width are the model's (``PcfModel.r``, ``PcfModel.sigma_m``);
  ``cfg`` supplies the synthesis parameters.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import fft as sfft

from socialfg.config import PcfConfig
from socialfg.errors import DataFormatError, InputError, ShapeError
from socialfg.imputation.walkable import walkable_map
from socialfg.types import BlindSpotGrid, Detections, GridSpec, Hypothesis, Obstacles, Trajectories

logger = logging.getLogger(__name__)

_SQRT_2PI = math.sqrt(2.0 * math.pi)
_BATCH = 64  # candidates drawn and evaluated at once in dart throwing


# --------------------------------------------------------------------------------------------
# 1. Radii and window
# --------------------------------------------------------------------------------------------

def radii(cfg: PcfConfig) -> NDArray:
    """The PCF radii ``r_min_m, r_min_m + r_step_m, ..., r_max_m`` (inclusive).

    Args:
        cfg: ``r_min_m``, ``r_max_m``, ``r_step_m``.
    Returns:
        (R,) float64, metres (defaults: 0.2, 0.3, ..., 5.0, R = 49).
    Raises:
        InputError: ``r_min_m <= 0``, ``r_step_m <= 0`` or ``r_max_m < r_min_m``.
    """
    if not cfg.r_min_m > 0:
        raise InputError(f"radii: r_min_m must be > 0, found {cfg.r_min_m}")
    if not cfg.r_step_m > 0:
        raise InputError(f"radii: r_step_m must be > 0, found {cfg.r_step_m}")
    if not cfg.r_max_m >= cfg.r_min_m:
        raise InputError(f"radii: r_max_m must be >= r_min_m = {cfg.r_min_m}, found {cfg.r_max_m}")
    n = int(math.floor((cfg.r_max_m - cfg.r_min_m) / cfg.r_step_m + 1e-9)) + 1
    return np.round(cfg.r_min_m + cfg.r_step_m * np.arange(n, dtype=np.float64), 9)


def window_covariance(mask: NDArray, cells_per_m: float, r: NDArray, *, n_angles: int = 32) -> NDArray:
    r"""Isotropised set covariance of a window: :math:`\bar\gamma_W(r) = \frac{1}{\pi}
    \int_0^\pi |W \cap (W + r(\cos\varphi, \sin\varphi))|\, d\varphi`.

    :math:`\gamma_W(v) = |W \cap (W + v)|` is computed for every integer cell shift at once as the
    autocorrelation of the zero-padded mask (FFT), times the cell area, then read at
    :math:`v = r(\cos\varphi, \sin\varphi)` by bilinear interpolation. For a rectangle
    :math:`a \times b` it equals :math:`(a - |v_x|)_+ (b - |v_y|)_+` (exactly, up to the
    angular quadrature). Since :math:`\gamma_W(v) = \gamma_W(-v)`, the ``n_angles`` angles
    :math:`\varphi_k = k\pi / n` cover the half circle.

    Args:
        mask: (H, W) bool, True = inside the window (cells of side ``1 / cells_per_m``).
        cells_per_m: grid resolution, cells per metre.
        r: (R,) float64, metres, >= 0.
        n_angles: number of angles on [0, pi).
    Returns:
        (R,) float64, m^2; 0 where no two window points are ``r`` apart.
    Raises:
        ShapeError: ``mask`` not 2-D or ``r`` not 1-D finite.
        InputError: ``cells_per_m <= 0``, ``n_angles < 1`` or negative radii.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ShapeError(f"window_covariance: mask must be 2-D (H, W), found shape {m.shape}")
    rr = _radii_array("window_covariance", r, positive=False)
    if not cells_per_m > 0:
        raise InputError(f"window_covariance: cells_per_m must be > 0, found {cells_per_m}")
    if n_angles < 1:
        raise InputError(f"window_covariance: n_angles must be >= 1, found {n_angles}")
    m = m.astype(bool)
    out = np.zeros(len(rr))
    if not m.any():
        return out
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    m = m[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1].astype(np.float64)  # bounding box
    h, w = m.shape
    ph, pw = sfft.next_fast_len(2 * h - 1, real=True), sfft.next_fast_len(2 * w - 1, real=True)
    f = sfft.rfft2(m, s=(ph, pw))
    ac = sfft.irfft2(f * np.conj(f), s=(ph, pw))  # ac[sy, sx] = sum_x m(x) m(x + s), circular
    ac = np.fft.fftshift(ac)  # zero shift at (ph // 2, pw // 2)
    np.maximum(ac, 0.0, out=ac)  # FFT round-off below 0
    cy, cx = ph // 2, pw // 2
    phi = np.pi * np.arange(n_angles) / n_angles
    sx = cx + (rr[:, None] * cells_per_m) * np.cos(phi)[None, :]  # (R, A) in cell units
    sy = cy + (rr[:, None] * cells_per_m) * np.sin(phi)[None, :]
    vals = _bilinear(ac, sy, sx)
    return vals.mean(axis=1) / cells_per_m**2


def _bilinear(img: NDArray, y: NDArray, x: NDArray) -> NDArray:
    """Bilinear read of ``img`` at fractional (row, col); 0 outside."""
    hh, ww = img.shape
    y0 = np.floor(y).astype(np.int64)
    x0 = np.floor(x).astype(np.int64)
    fy, fx = y - y0, x - x0
    out = np.zeros(y.shape)
    for dy, wy in ((0, 1.0 - fy), (1, fy)):
        for dx, wx in ((0, 1.0 - fx), (1, fx)):
            iy, ix = y0 + dy, x0 + dx
            ok = (iy >= 0) & (iy < hh) & (ix >= 0) & (ix < ww)
            out[ok] += (wy * wx)[ok] * img[iy[ok], ix[ok]]
    return out


def _radii_array(where: str, r: NDArray, *, positive: bool = True) -> NDArray:
    rr = np.asarray(r, dtype=np.float64)
    if rr.ndim != 1 or not np.all(np.isfinite(rr)):
        raise ShapeError(f"{where}: r must be a finite 1-D array, found shape {rr.shape}")
    if positive and np.any(rr <= 0):
        raise InputError(f"{where}: r must be > 0 (the estimator divides by 2 pi r), found min {rr.min()}")
    if not positive and np.any(rr < 0):
        raise InputError(f"{where}: r must be >= 0, found min {rr.min()}")
    return rr


def _points_array(where: str, points: NDArray) -> NDArray:
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 2))
    if p.ndim != 2 or p.shape[1] != 2:
        raise ShapeError(f"{where}: points must have shape (n, 2), found {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ShapeError(f"{where}: points contain NaN or inf")
    return p


# --------------------------------------------------------------------------------------------
# 2. Estimator
# --------------------------------------------------------------------------------------------

def _kernel(u: NDArray, sigma_m: float) -> NDArray:
    """1-D normalised Gaussian :math:`k_\\sigma(u)`, 1/m."""
    return np.exp(-0.5 * (u / sigma_m) ** 2) / (sigma_m * _SQRT_2PI)


def pcf_normaliser(r: NDArray, *, n: int, area_m2: float, window_cov: NDArray | None = None) -> NDArray:
    r"""Factor c(r) with :math:`\hat g(r) = c(r)\, S(r)`, :math:`S(r) = \sum_{i<j} k_\sigma(r - d_{ij})`.

    :math:`c(r) = \frac{|W|^2}{n(n-1)} \frac{2}{2\pi r\, \bar\gamma_W(r)}` (the 2: each unordered
    pair appears twice in :math:`\sum_{i \ne j}`); :math:`\bar\gamma_W = |W|` without edge
    correction. c = 0 for n < 2 and where :math:`\bar\gamma_W(r) <= 0`.

    Args:
        r: (R,) float64, metres, > 0.
        n: number of points the pattern is normalised for.
        area_m2: |W|, m^2, > 0.
        window_cov: (R,) float64 m^2 (:func:`window_covariance`) or None.
    Returns:
        (R,) float64, m (g is dimensionless, S is in 1/m).
    """
    rr = _radii_array("pcf_normaliser", r)
    if not area_m2 > 0:
        raise InputError(f"pcf_normaliser: area_m2 must be > 0, found {area_m2}")
    if n < 2:
        return np.zeros(len(rr))
    if window_cov is None:
        gam = np.full(len(rr), float(area_m2))
    else:
        gam = np.asarray(window_cov, dtype=np.float64)
        if gam.shape != rr.shape or not np.all(np.isfinite(gam)):
            raise ShapeError(f"pcf_normaliser: window_cov must be finite with shape {rr.shape}, found {gam.shape}")
    c = np.zeros(len(rr))
    ok = gam > 0
    c[ok] = area_m2**2 / (n * (n - 1.0)) / (np.pi * rr[ok] * gam[ok])
    return c


def pcf_estimate(points: NDArray, *, r: NDArray, sigma_m: float, area_m2: float,
                 window_cov: NDArray | None = None) -> NDArray:
    r"""Pair correlation function of a point pattern (Öztireli & Gross 2012, kernel estimator).

    .. math:: \hat g(r) = \frac{|W|^2}{n(n-1)} \sum_{i \ne j}
              \frac{k_\sigma(r - |x_i - x_j|)}{2\pi r\, \bar\gamma_W(r)}

    (density normalisation :math:`\lambda^2 \approx n(n-1)/|W|^2`; :math:`\bar\gamma_W = |W|`
    when ``window_cov`` is None, i.e. no edge correction). Vectorised over pairs.

    Args:
        points: (n, 2) float64, metres, all inside the window W.
        r: (R,) float64, metres, > 0.
        sigma_m: kernel standard deviation, metres, > 0.
        area_m2: |W|, m^2.
        window_cov: (R,) float64, m^2, :math:`\bar\gamma_W(r)` from :func:`window_covariance`, or None.
    Returns:
        (R,) float64, dimensionless; zeros when n < 2 (no pairs) and where
        :math:`\bar\gamma_W(r) = 0`.
    Raises:
        ShapeError: points not (n, 2) finite, r not 1-D, window_cov not (R,).
        InputError: non-positive r, sigma_m or area_m2.
    """
    p = _points_array("pcf_estimate", points)
    rr = _radii_array("pcf_estimate", r)
    if not sigma_m > 0:
        raise InputError(f"pcf_estimate: sigma_m must be > 0, found {sigma_m}")
    c = pcf_normaliser(rr, n=len(p), area_m2=area_m2, window_cov=window_cov)
    if len(p) < 2:
        return c
    return c * _pair_sums(p, rr, sigma_m)


def _pair_sums(p: NDArray, r: NDArray, sigma_m: float) -> NDArray:
    """(R,) :math:`S(r) = \\sum_{i<j} k_\\sigma(r - d_{ij})`, pairs beyond the kernel's reach skipped."""
    iu, ju = np.triu_indices(len(p), k=1)
    d = np.hypot(p[iu, 0] - p[ju, 0], p[iu, 1] - p[ju, 1])
    d = d[d <= r[-1] + 8.0 * sigma_m] if len(r) else d[:0]  # exp(-32) ~ 1e-14 beyond
    out = np.zeros(len(r))
    for s in range(0, len(d), 65536):  # bounded memory for large frames
        out += _kernel(r[None, :] - d[s:s + 65536, None], sigma_m).sum(axis=0)
    return out


# --------------------------------------------------------------------------------------------
# 3. Incremental sums
# --------------------------------------------------------------------------------------------

class PairSums:
    r"""Unnormalised kernel sums :math:`S(r) = \sum_{i<j} k_\sigma(r - d_{ij})` of a growing pattern.

    Adding a point costs O(n R) (its pairs with the n current points only); the PCF is
    :math:`\hat g = c(r) S(r)` with :func:`pcf_normaliser`.

    Args:
        r: (R,) float64, metres, > 0.
        sigma_m: kernel standard deviation, metres.
        points: (n, 2) float64 initial pattern (metres), or None for an empty one.
    """

    __slots__ = ("r", "sigma_m", "_pts", "_n", "sums")

    def __init__(self, r: NDArray, *, sigma_m: float, points: NDArray | None = None) -> None:
        self.r = _radii_array("PairSums", r)
        if not sigma_m > 0:
            raise InputError(f"PairSums: sigma_m must be > 0, found {sigma_m}")
        self.sigma_m = float(sigma_m)
        p = _points_array("PairSums", np.zeros((0, 2)) if points is None else points)
        self._pts = np.zeros((max(16, 2 * len(p)), 2))
        self._pts[:len(p)] = p
        self._n = len(p)
        self.sums = _pair_sums(p, self.r, self.sigma_m) if len(p) >= 2 else np.zeros(len(self.r))

    @property
    def n(self) -> int:
        return self._n

    @property
    def points(self) -> NDArray:
        """(n, 2) float64 current pattern (a read-only view)."""
        v = self._pts[:self._n]
        v.setflags(write=False)
        return v

    def copy(self) -> "PairSums":
        """An independent copy (same points and sums)."""
        out = PairSums.__new__(PairSums)
        out.r, out.sigma_m, out._n = self.r, self.sigma_m, self._n
        out._pts = self._pts.copy()
        out.sums = self.sums.copy()
        return out

    def delta(self, p: NDArray) -> NDArray:
        """(R,) the increase of S if ``p`` (2,) were added: :math:`\\sum_i k_\\sigma(r - |p - x_i|)`."""
        q = np.asarray(p, dtype=np.float64).reshape(2)
        return self.delta_many(q[None, :])[0]

    def delta_many(self, cand: NDArray) -> NDArray:
        """(B, R) the increase of S for each of B candidates (B, 2), each added alone."""
        c = np.asarray(cand, dtype=np.float64).reshape(-1, 2)
        pts = self._pts[:self._n]
        d = np.hypot(c[:, None, 0] - pts[None, :, 0], c[:, None, 1] - pts[None, :, 1])  # (B, n)
        return _kernel(self.r[None, None, :] - d[:, :, None], self.sigma_m).sum(axis=1)

    def candidate_sums(self, p: NDArray) -> NDArray:
        """(R,) what S would be with ``p`` (2,) added, without committing it."""
        return self.sums + self.delta(p)

    def add_point(self, p: NDArray, *, delta: NDArray | None = None) -> None:
        """Commit ``p`` (2,); ``delta`` = a precomputed :meth:`delta` of ``p`` (saves the work)."""
        q = np.asarray(p, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(q)):
            raise ShapeError("PairSums.add_point: p contains NaN or inf")
        self.sums = self.sums + (self.delta(q) if delta is None else np.asarray(delta, dtype=np.float64))
        if self._n == len(self._pts):
            self._pts = np.concatenate([self._pts, np.zeros_like(self._pts)])
        self._pts[self._n] = q
        self._n += 1

    def pcf(self, *, n: int | None = None, area_m2: float, window_cov: NDArray | None = None) -> NDArray:
        """(R,) :math:`\\hat g = c(r) S(r)` normalised for ``n`` points (default: the current count)."""
        c = pcf_normaliser(self.r, n=self._n if n is None else int(n), area_m2=area_m2, window_cov=window_cov)
        return c * self.sums


# --------------------------------------------------------------------------------------------
# 4. Model and learning
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class PcfModel:
    """Target of the PCF baseline, learned from a training split (:func:`learn_pcf`).

    Attributes:
        r: (R,) float64, metres.
        g: (R,) float64, dimensionless target PCF at ``r``.
        density: people per m^2 of walkable area, mean over the training frames used.
        count_mean, count_std: people per training frame (in the training window; informative).
        sigma_m: kernel standard deviation of the estimator behind ``g``, metres.
        n_frames: training frames averaged into ``g``.
    """

    r: NDArray
    g: NDArray
    density: float
    count_mean: float = 0.0
    count_std: float = 0.0
    sigma_m: float = 0.25
    n_frames: int = 0

    def __post_init__(self) -> None:
        r = np.ascontiguousarray(self.r, dtype=np.float64)
        g = np.ascontiguousarray(self.g, dtype=np.float64)
        if r.ndim != 1 or g.shape != r.shape:
            raise ShapeError(f"PcfModel.g: expected shape {r.shape} like PcfModel.r, found {g.shape}")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(g))):
            raise ShapeError("PcfModel.r/g: contain NaN or inf")
        if np.any(r <= 0):
            raise InputError(f"PcfModel.r: radii must be > 0, found min {r.min()}")
        if not (math.isfinite(self.density) and self.density >= 0):
            raise InputError(f"PcfModel.density: expected a finite value >= 0, found {self.density}")
        if not self.sigma_m > 0:
            raise InputError(f"PcfModel.sigma_m: expected > 0, found {self.sigma_m}")
        r.setflags(write=False)
        g.setflags(write=False)
        object.__setattr__(self, "r", r)
        object.__setattr__(self, "g", g)

    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` (temp file then rename)."""
        from socialfg.atomic import atomic_path

        with atomic_path(path, ".npz") as tmp:
            np.savez_compressed(tmp, r=self.r, g=self.g, scalars=np.array(
                [self.density, self.count_mean, self.count_std, self.sigma_m, self.n_frames], dtype=np.float64))

    @staticmethod
    def load(path: str | Path) -> "PcfModel":
        """Read a model written by :meth:`save`; raises ``DataFormatError`` naming the file."""
        try:
            with np.load(path) as z:
                dens, cm, cs, sig, nf = (float(v) for v in z["scalars"])
                return PcfModel(z["r"], z["g"], dens, cm, cs, sig, int(nf))
        except (OSError, KeyError, ValueError) as exc:
            raise DataFormatError(f"{path}: not a PCF model file ({exc})") from exc


def learn_pcf(train: Trajectories, *, cfg: PcfConfig, cells_per_m: float = 8.0,
              walkable_dilate_m: float = 0.5, obstacles: Obstacles | None = None) -> PcfModel:
    r"""Target PCF and density from a training split (paper §Baselines: "extracted by analyzing
    the historical data :math:`\mathcal{H}`").

    The window W is the walkable mask of all training positions
    (:func:`~socialfg.imputation.walkable.walkable_map` at ``cells_per_m``, dilated by
    ``walkable_dilate_m``), :math:`|W|` = its cells times the cell area. Over every
    ``cfg.train_frame_stride``-th frame: ``g`` = mean of the edge-corrected :func:`pcf_estimate`
    over the frames with n >= 2 people; ``density`` = mean of :math:`n / |W|` and
    ``count_mean``/``count_std`` = mean/std of n over all those frames (a frame with one person
    still informs the density). The density, not a count histogram, later sets how many people
    the synthesis adds (see the module docstring).

    Args:
        train: training trajectories (metres, world frame).
        cfg: ``sigma_m``, radii, ``train_frame_stride``.
        cells_per_m: resolution of the window mask.
        walkable_dilate_m: dilation of the walkable mask, metres.
        obstacles: the scene's walls (the walkable mask does not cross them; as the imputation's).
    Returns:
        the model.
    Raises:
        InputError: an empty split, no sampled frame with two people, or a bad stride/resolution.
    """
    if len(train) == 0:
        raise InputError("learn_pcf: the training split has no rows")
    if cfg.train_frame_stride < 1:
        raise InputError(f"learn_pcf: cfg.train_frame_stride must be >= 1, found {cfg.train_frame_stride}")
    if not cfg.sigma_m > 0:
        raise InputError(f"learn_pcf: cfg.sigma_m must be > 0, found {cfg.sigma_m}")
    r = radii(cfg)
    walk = walkable_map(train.pos, cells_per_m=cells_per_m, dilate_m=walkable_dilate_m, obstacles=obstacles)
    area = float(walk.mask.sum()) * walk.grid.cell_area_m2
    gam = window_covariance(walk.mask, walk.grid.cells_per_m, r)
    counts, gs = [], []
    for f in train.frames[::cfg.train_frame_stride]:
        pts = train.pos[train.frame_slice(int(f))]
        counts.append(len(pts))
        if len(pts) >= 2:
            gs.append(pcf_estimate(pts, r=r, sigma_m=cfg.sigma_m, area_m2=area, window_cov=gam))
    if not gs:
        raise InputError("learn_pcf: no sampled training frame has two or more people")
    n = np.asarray(counts, dtype=np.float64)
    model = PcfModel(r=r, g=np.mean(gs, axis=0), density=float(np.mean(n) / area), count_mean=float(n.mean()),
                     count_std=float(n.std()), sigma_m=cfg.sigma_m, n_frames=len(gs))
    logger.debug("learn_pcf: %d frames, window %.1f m^2, density %.4f /m^2", len(gs), area, model.density)
    return model


# --------------------------------------------------------------------------------------------
# 5. Synthesis
# --------------------------------------------------------------------------------------------

def pcf_impute(det: Detections, blind: BlindSpotGrid, model: PcfModel, *, robot_pos: NDArray, cfg: PcfConfig,
               r_nav_m: float, hypotheses: int, rng: np.random.Generator, walkable: NDArray | None = None,
               min_separation_m: float = 0.35, sensor_sigma_m: float = 0.1) -> list[Hypothesis]:
    r"""The PCF baseline (paper §Baselines; Öztireli & Gross 2012 dart throwing): H completed crowds.

    Per hypothesis: W = cells within ``r_nav_m`` of the robot (and walkable), U = W's unseen cells
    (``p_unseen >= 0.5``); the visible detections in W start the pattern; candidates drawn
    uniformly in U are kept under the acceptance rule of the module docstring until
    :math:`N_{add} = \max(0, \mathrm{round}(\lambda |W|) - n_{vis})` are added or
    ``cfg.max_darts`` were tried; then optional refinement (``cfg.refine_steps``).

    Args:
        det: detections (metres, world frame); those in W are the visible pattern.
        blind: p(v(x)=0) on the grid.
        model: target PCF and density (:func:`learn_pcf`).
        robot_pos: (2,) float64, metres, world frame.
        cfg: ``tolerance``, ``relax_factor``, ``max_failures``, ``max_darts``, ``refine_steps``.
        r_nav_m: radius of the window around the robot, metres.
        hypotheses: number H of hypotheses.
        rng: random generator (its children seed the hypotheses).
        walkable: (H, W) bool on ``blind.grid`` or None.
        min_separation_m: no added point closer than this to any point, metres.
        sensor_sigma_m: standard deviation of ``Hypothesis.cov``, metres.
    Returns:
        H hypotheses with only the added points (``community = -1``, ``vel = 0``).
    Raises:
        ShapeError: ``robot_pos`` not (2,), ``walkable`` not the grid's shape.
        InputError: non-positive ``r_nav_m`` or negative ``hypotheses``/``min_separation_m``.
    """
    robot = np.asarray(robot_pos, dtype=np.float64).reshape(-1)
    if robot.shape != (2,) or not np.all(np.isfinite(robot)):
        raise ShapeError(f"pcf_impute: robot_pos must be finite with shape (2,), found {robot.shape}")
    if not r_nav_m > 0:
        raise InputError(f"pcf_impute: r_nav_m must be > 0, found {r_nav_m}")
    if hypotheses < 0:
        raise InputError(f"pcf_impute: hypotheses must be >= 0, found {hypotheses}")
    if not min_separation_m >= 0:
        raise InputError(f"pcf_impute: min_separation_m must be >= 0, found {min_separation_m}")
    if cfg.max_failures < 1 or cfg.max_darts < 0 or not cfg.relax_factor >= 1 or not cfg.tolerance >= 0:
        raise InputError("pcf_impute: cfg needs max_failures >= 1, max_darts >= 0, relax_factor >= 1, "
                         f"tolerance >= 0; found {cfg}")
    grid = blind.grid
    cpm = grid.cells_per_m
    # Window W and unseen cells U.
    c = grid.centers()
    win = (c[..., 0] - robot[0]) ** 2 + (c[..., 1] - robot[1]) ** 2 <= r_nav_m**2
    if walkable is not None:
        wk = np.asarray(walkable)
        if wk.shape != grid.shape:
            raise ShapeError(f"pcf_impute: walkable must have the grid's shape {grid.shape}, found {wk.shape}")
        win &= wk.astype(bool)
    unseen = win & (blind.p_unseen >= 0.5)
    uy, ux = np.nonzero(unseen)
    u_corner = grid.origin + np.stack([ux, uy], axis=1) / cpm  # lower-left corner of each U cell
    area = float(win.sum()) * grid.cell_area_m2
    # Visible pattern: detections whose cell is in W.
    det_pos = np.asarray(det.pos, dtype=np.float64).reshape(-1, 2)
    iy, ix, inside = grid.to_index(det_pos)
    vis_in = np.zeros(len(det_pos), dtype=bool)
    vis_in[inside] = win[iy[inside], ix[inside]]
    vis = det_pos[vis_in]
    n_total = int(round(model.density * area))
    n_add = max(0, n_total - len(vis))
    if len(uy) == 0:
        n_add = 0
    r, g_t, sigma = model.r, model.g, model.sigma_m
    gam = window_covariance(win, cpm, r) if area > 0 else np.zeros(len(r))
    base = PairSums(r, sigma_m=sigma, points=vis)
    if area > 0:
        c_final = pcf_normaliser(r, n=max(n_total, len(vis)), area_m2=area, window_cov=gam)
        g_ref = np.maximum(g_t, c_final * base.sums)
    else:
        c_final, g_ref = np.zeros(len(r)), g_t
    logger.debug("pcf_impute: |W| = %.1f m^2, %d unseen cells, %d visible, N = %d, N_add = %d",
                 area, len(uy), len(vis), n_total, n_add)
    var = sensor_sigma_m**2
    out: list[Hypothesis] = []
    for h, gen in enumerate(rng.spawn(hypotheses)):
        ps = base.copy()
        added, darts, tol = _dart_throw(ps, gen, cfg=cfg, n_add=n_add, u_corner=u_corner, cpm=cpm, c_final=c_final,
                            g_ref=g_ref, min_sep=min_separation_m)
        pts = np.asarray(ps.points)
        if cfg.refine_steps > 0 and added > 0 and area > 0:
            pts = _refine(pts, len(vis), cfg.refine_steps, r=r, sigma=sigma, g_t=g_t, unseen=unseen, grid=grid,
                          c=pcf_normaliser(r, n=len(pts), area_m2=area, window_cov=gam), min_sep=min_separation_m)
        if area > 0:
            g_fin = pcf_estimate(pts, r=r, sigma_m=sigma, area_m2=area, window_cov=gam)
        else:
            g_fin = np.zeros(len(r))
        err = float(np.max(np.abs(g_fin - g_t))) if len(r) else 0.0
        new = pts[len(vis):]
        v = len(new)
        out.append(Hypothesis(h=h, pos=new, vel=np.zeros((v, 2)), community=np.full(v, -1, dtype=np.int64),
                              cov=np.broadcast_to(var * np.eye(2), (v, 2, 2)).copy(), error=err))
        logger.debug("pcf hypothesis %d: %d of %d added after %d darts (tolerance %.3g), error %.3f",
                     h, v, n_add, darts, tol, err)
    return out


def _dart_throw(ps: PairSums, gen: np.random.Generator, *, cfg: PcfConfig, n_add: int, u_corner: NDArray,
                cpm: float, c_final: NDArray, g_ref: NDArray, min_sep: float) -> int:
    """Generalised dart throwing (module docstring, "Acceptance rule"); commits into ``ps``.

    Candidates come in batches; within a batch the first acceptable one (in draw order, with the
    tolerance each would see after the rejections before it) is accepted, the later ones are
    updated with its pairs and the scan goes on, exactly as one candidate at a time.
    Returns the number of points added, of candidates tried and the final tolerance.
    """
    tol, fails, darts, added = float(cfg.tolerance), 0, 0, 0
    mf, relax = int(cfg.max_failures), float(cfg.relax_factor)
    min_sep2 = min_sep**2
    r, sigma = ps.r, ps.sigma_m
    while added < n_add and darts < cfg.max_darts:
        b = min(_BATCH, cfg.max_darts - darts)
        cand = u_corner[gen.integers(len(u_corner), size=b)] + gen.random((b, 2)) / cpm
        delta = ps.delta_many(cand)  # (b, R)
        pts = ps.points
        if len(pts):
            d2 = ((cand[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2).min(axis=1)
        else:
            d2 = np.full(b, np.inf)
        pos = 0
        while pos < b and added < n_add:
            m = b - pos
            excess = ((ps.sums[None, :] + delta[pos:]) * c_final[None, :] - g_ref[None, :]).max(axis=1)
            tol_j = tol * relax ** ((fails + np.arange(m)) // mf)
            ok = (d2[pos:] >= min_sep2) & (excess <= tol_j)
            hit = np.flatnonzero(ok)
            if len(hit) == 0:
                tol *= relax ** ((fails + m) // mf)
                fails = (fails + m) % mf
                pos = b
                break
            j = int(hit[0])
            tol = float(tol_j[j])
            fails = 0
            k = pos + j
            p = cand[k]
            ps.add_point(p, delta=delta[k])
            added += 1
            rest = slice(k + 1, b)
            dv = cand[rest] - p
            dd2 = (dv**2).sum(axis=1)
            d2[rest] = np.minimum(d2[rest], dd2)
            delta[rest] += _kernel(r[None, :] - np.sqrt(dd2)[:, None], sigma)
            pos = k + 1
        darts += pos
    return added, darts, tol


def _refine(pts: NDArray, n_fixed: int, steps: int, *, r: NDArray, sigma: float, g_t: NDArray, unseen: NDArray,
            grid: GridSpec, c: NDArray, min_sep: float) -> NDArray:
    r"""Gradient descent of :math:`E = \sum_r (c(r) S(r) - g_t(r))^2` over ``pts[n_fixed:]``.

    :math:`\partial E / \partial x_a = \sum_r 2 (g - g_t)\, c \sum_j k'_\sigma(r - d_{aj})\,
    (-(x_a - x_j)/d_{aj})`, with :math:`k'_\sigma(u) = -u k_\sigma(u)/\sigma^2`. Each step moves
    the added points by at most ``step`` (start sigma / 4, halved when E does not decrease);
    a point whose move leaves U or comes within ``min_sep`` of another stays put.
    """
    p = pts.copy()
    a = slice(n_fixed, len(p))

    def energy(q: NDArray) -> tuple[float, NDArray]:
        s = _pair_sums(q, r, sigma)
        res = c * s - g_t
        return float(res @ res), res

    e, res = energy(p)
    step = 0.25 * sigma
    for _ in range(steps):
        diff = p[a, None, :] - p[None, :, :]  # (A, n, 2)
        d = np.sqrt((diff**2).sum(axis=2))
        d_safe = np.where(d > 0, d, np.inf)
        u = r[None, None, :] - d[:, :, None]
        dk = (u / sigma**2) * _kernel(u, sigma)  # d/dd of k(r - d) = -k'(r - d) = u k / sigma^2
        wgt = (dk * (2.0 * res * c)[None, None, :]).sum(axis=2)  # (A, n) dE/dd_aj
        grad = (wgt[:, :, None] * diff / d_safe[:, :, None]).sum(axis=1)  # (A, 2)
        gmax = float(np.max(np.hypot(grad[:, 0], grad[:, 1])))
        if not gmax > 0:
            break
        while step > 1e-3 * sigma:
            q = p.copy()
            q[a] = p[a] - step * grad / gmax
            iy, ix, inside = grid.to_index(q[a])
            good = inside.copy()
            good[inside] = unseen[iy[inside], ix[inside]]
            _revert(q, p, n_fixed, ~good)
            for _ in range(len(q)):  # reverting one point may expose another's conflict
                if min_sep <= 0:
                    break
                dq = np.sqrt(((q[a, None, :] - q[None, :, :]) ** 2).sum(axis=2))
                dq[np.arange(len(q) - n_fixed), np.arange(n_fixed, len(q))] = np.inf
                moved = np.any(q[a] != p[a], axis=1)
                bad = moved & (dq.min(axis=1) < min_sep)
                if not bad.any():
                    break
                _revert(q, p, n_fixed, bad)
            e_new, res_new = energy(q)
            if e_new < e:
                p, e, res = q, e_new, res_new
                break
            step *= 0.5
        else:
            break
    return p


def _revert(q: NDArray, p: NDArray, n_fixed: int, which: NDArray) -> None:
    """Put the added points flagged in ``which`` (A,) back to their positions in ``p`` (in place)."""
    idx = n_fixed + np.flatnonzero(which)
    q[idx] = p[idx]
