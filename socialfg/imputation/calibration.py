r"""Calibration of the tie score into a probability, beyond the paper (see ``occupancy.py``).

The paper's :math:`p(o \mid v=0, c_k, Z)` is only "proportional to" the product of tie maps. We
fit :math:`q = \sigma(a f + b + \sum_i c_i g_i(x))` with :math:`f = L_{k^*}(x)`, the log tie product
of the most likely community :math:`k^* = \arg\max_k \phi_k(x)`, and (``imputation.context_features``)
the cell's context :math:`g_i` (distance to the nearest detection, log count of detections within
2 m, distance to the robot, and with ``imputation.shadow_features`` the scan's shadow;
``occupancy.context_features``), on unseen cells of the *training*
split, where the hidden people are known. Two targets (``Calibration.target``):

* ``"kernel"`` (default): :math:`y(x) = \min(1, \sum_{p\,hidden} e^{-|x-p|^2 / 2\sigma^2})`, the
  ground-truth occupancy map of the *hidden* people (the evaluation's pi restricted to them,
  sigma = 0.5 m). So q(x) estimates E[pi_hidden(x)], in the same units as the evaluated map. Adding
  a virtual agent at x raises the estimate there by 1 (clipped), which lowers the expected squared
  error at x iff the occupancy not yet explained exceeds 1/2: ``eps_s = 0.5`` is that break-even.
* ``"disk"``: the probability of a hidden person within ``label_radius_m`` (a hit of the recall
  metric), fitted with 0/1 labels.
"""
from __future__ import annotations

import logging
import math
from typing import Final

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

from socialfg.config import ImputationConfig
from socialfg.errors import ConvergenceError, ShapeError
from socialfg.imputation.occupancy import BASE_CONTEXT_FEATURES, CONTEXT_FEATURES, build_state, context_features
from socialfg.imputation.sampling import disk_cells
from socialfg.imputation.shadow import near_rows
from socialfg.ties.lookup import TieLookup
from socialfg.types import BlindSpotGrid, Calibration, Communities, Detections

logger = logging.getLogger(__name__)

RIDGE: Final = 1e-3  # L2 penalty on the standardised slope and intercept (keeps separable data finite)
UNSEEN_MIN: Final = 1.0 - 1e-9  # a cell counts as unseen when p_unseen >= this


def fit_calibration(features: NDArray, labels: NDArray, *, label_radius_m: float,
                    target: str = "disk", kernel_sigma_m: float = 0.5,
                    max_iter: int = 100, tol: float = 1e-10) -> Calibration:
    r"""Logistic regression :math:`p = \sigma(a f + b + \sum_i c_i g_i)` by damped Newton (IRLS), tiny ridge.

    Column 0 of ``features`` is the log tie product f; further columns are the context features
    :math:`g_i` (``socialfg.imputation.occupancy.CONTEXT_FEATURES``, in that order). Each column is
    standardised, the penalised log-likelihood
    :math:`\sum_n [y_n \log p_n + (1-y_n)\log(1-p_n)] - \tfrac{\lambda}{2}\|w'\|^2`,
    :math:`\lambda` = :data:`RIDGE`, is maximised (strictly concave, so Newton with step halving
    converges), and the weights are mapped back to the raw features.

    Choice (degenerate data): with no samples the default ``Calibration(1, 0)`` is returned; when
    all labels are equal, or the tie feature is constant and there is no context, the slope is kept
    at ``a = 1`` (the tie score's odds) and ``b = logit(r) - mean(f)`` with the Laplace rate
    ``r = (n_pos + 1) / (n + 2)``, so q equals the observed base rate at the mean feature. A
    constant column gets weight 0.

    Args:
        features: (n,) log tie products, or (n, 1 + d) with d context features.
        labels: (n,) bool or float in [0, 1] (soft labels of the ``"kernel"`` target).
        target, kernel_sigma_m: stored in the result (what the labels mean).
        label_radius_m: metres, stored in the result.
        max_iter, tol: Newton iterations and convergence tolerance on the step.
    Returns:
        the calibration (``context`` holds the d context weights; empty for (n,) features).
    Raises:
        ShapeError: features and labels of different lengths or non-finite features.
        ConvergenceError: Newton did not converge in ``max_iter`` iterations.
    """
    f = np.asarray(features, dtype=np.float64)
    f = f.reshape(-1, 1) if f.ndim == 1 else f
    y = np.clip(np.asarray(labels, dtype=np.float64).reshape(-1), 0.0, 1.0)
    if f.ndim != 2 or len(f) != len(y):
        raise ShapeError(f"fit_calibration: {len(f)} feature rows but {len(y)} labels")
    if not np.all(np.isfinite(f)):
        raise ShapeError("fit_calibration: features contain NaN or inf")
    n, d = f.shape
    n_ctx = d - 1

    def make(a_: float, b_: float, ctx: tuple[float, ...] = ()) -> Calibration:
        return Calibration(a_, b_, label_radius_m, target, kernel_sigma_m, context=ctx)

    if n == 0:
        return make(1.0, 0.0, (0.0,) * n_ctx if n_ctx else ())
    n_pos = float(y.sum())
    mu, sd = f.mean(axis=0), f.std(axis=0)
    live = sd >= 1e-12
    if y.max() - y.min() < 1e-12 or not live.any() or (n_ctx == 0 and not live[0]):
        r = (n_pos + 1) / (n + 2)
        b = math.log(r / (1 - r))
        logger.info("fit_calibration: degenerate data (%.1f of %d positive); a = 1, b = %.3f", n_pos, n, b)
        return make(1.0, b - float(mu[0]), (0.0,) * n_ctx if n_ctx else ())
    cols = np.flatnonzero(live)
    x = np.column_stack([(f[:, cols] - mu[cols]) / sd[cols], np.ones(n)])
    yf = y
    w = np.zeros(x.shape[1])

    def objective(w_: NDArray) -> float:
        z = x @ w_
        # log sigma(z) = -logaddexp(0, -z); log(1 - sigma(z)) = -logaddexp(0, z)
        return float(-(yf * np.logaddexp(0, -z) + (1 - yf) * np.logaddexp(0, z)).sum() - 0.5 * RIDGE * w_ @ w_)

    obj = objective(w)
    for _ in range(max_iter):
        p = expit(x @ w)
        grad = x.T @ (yf - p) - RIDGE * w
        hess = (x * (p * (1 - p))[:, None]).T @ x + RIDGE * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        t = 1.0
        while t > 1e-8:
            cand = objective(w + t * step)
            if cand >= obj - 1e-12:
                break
            t *= 0.5
        w = w + t * step
        obj = objective(w)
        if np.max(np.abs(t * step)) < tol * (1 + np.max(np.abs(w))):
            break
    else:
        raise ConvergenceError(f"fit_calibration: Newton did not converge in {max_iter} iterations")
    coef = np.zeros(d)
    coef[cols] = w[:-1] / sd[cols]
    b = float(w[-1] - coef @ mu)
    return make(float(coef[0]), b, tuple(float(c) for c in coef[1:]))


def calibration_logit(calibration: Calibration, features: NDArray) -> NDArray:
    """The fitted logit :math:`a f + b + \\sum_i c_i g_i` of feature rows as :func:`fit_calibration` takes them."""
    f = np.asarray(features, dtype=np.float64)
    f = f.reshape(-1, 1) if f.ndim == 1 else f
    w = np.r_[calibration.a, np.asarray(calibration.context, dtype=np.float64)]
    if f.shape[1] != len(w):
        raise ShapeError(f"calibration_logit: {f.shape[1]} feature columns for {len(w)} weights")
    return f @ w + calibration.b


def recalibrate(calibration: Calibration, features: NDArray, labels: NDArray) -> Calibration:
    r"""Platt re-fit on held-out samples: :math:`q' = \sigma(\alpha z + \beta)`, z the fitted logit.

    Beyond the paper (``imputation.recalibrate``). Fitted on the validation part, later in time
    than the training part, it corrects q's scale where the crowd drifted (density is not
    stationary over a HERMES run) without re-learning which features matter. The result is the
    same logistic form with every weight scaled by :math:`\alpha` and the intercept
    :math:`\alpha b + \beta`. No samples: ``calibration`` unchanged.
    """
    f = np.asarray(features, dtype=np.float64)
    if len(f) == 0:
        return calibration
    z = calibration_logit(calibration, f)
    p = fit_calibration(z, labels, label_radius_m=calibration.label_radius_m, target=calibration.target,
                        kernel_sigma_m=calibration.kernel_sigma_m)
    alpha, beta = p.a, p.b
    return Calibration(alpha * calibration.a, alpha * calibration.b + beta, calibration.label_radius_m,
                       calibration.target, calibration.kernel_sigma_m,
                       context=tuple(alpha * c for c in calibration.context),
                       gate_min_density=calibration.gate_min_density, draw_min_q=calibration.draw_min_q)


def calibration_samples(detections: Detections, communities: Communities, blind: BlindSpotGrid,
                        lookup: TieLookup, hidden_pos: NDArray, *, robot_pos: NDArray,
                        cfg: ImputationConfig, walkable: NDArray | None = None,
                        label_radius_m: float, rng: np.random.Generator | None = None,
                        max_samples: int = 2000, target: str = "disk",
                        kernel_sigma_m: float = 0.5, context: bool = False) -> tuple[NDArray, NDArray]:
    r"""Training pairs (feature, label) for :func:`fit_calibration` from one training frame.

    Cells: unseen (``p_unseen >= 1 - 1e-9``), walkable, farther than ``cfg.min_separation_m`` from
    every detection (where q can be non-zero) and within ``cfg.r_nav_m`` of the robot. Feature:
    :math:`L_{k^*}(x)`, :math:`k^* = \arg\max_k \phi_k(x)`. Label: a hidden person (``hidden_pos``,
    ground truth, *training split only*) within ``label_radius_m`` of the cell centre.

    Args:
        detections, communities, blind, lookup, walkable, cfg: as :func:`occupancy_map`.
        hidden_pos: (P, 2) float64, metres, world frame: people present but not detected.
        robot_pos: (2,) float64, metres, world frame.
        label_radius_m: metres.
        rng: used to subsample when more than ``max_samples`` cells qualify (None: first cells).
        max_samples: at most this many cells.
        context: also return the cells' context features (columns 1.. of the features).
    Returns:
        features (n,) float64, or with ``context`` (n, 1 + 3), or (n, 1 + len(CONTEXT_FEATURES)) when
        ``cfg.shadow_features`` is not ``"off"`` (with ``"near"`` the shadow rows other than
        :func:`~socialfg.imputation.shadow.near_rows` are 0), and labels (n,): bool for ``"disk"``, float in [0, 1] for ``"kernel"``
        (the clipped kernel sum of the hidden people, see the module docstring).
    """
    st = build_state(detections, communities, blind, lookup, Calibration(), cfg=cfg, walkable=walkable)
    grid = blind.grid
    cells = disk_cells(grid, robot_pos, cfg.r_nav_m)
    pu = blind.p_unseen.ravel()[cells]
    cells = cells[(pu >= UNSEEN_MIN) & (st.base.ravel()[cells] > 0)]
    if len(cells) > max_samples:
        if rng is not None:
            cells = np.sort(rng.choice(cells, size=max_samples, replace=False))
        else:
            cells = cells[:max_samples]
    kk, h, w = st.L.shape
    kstar = np.argmax(st.phi.reshape(kk, -1)[:, cells], axis=0)
    feat = st.L.reshape(kk, -1)[kstar, cells]
    if context:
        n = len(CONTEXT_FEATURES) if cfg.shadow_features != "off" else len(BASE_CONTEXT_FEATURES)
        ctx = context_features(grid, detections.pos, robot_pos, cells=cells, n=n, shadow_range=blind.shadow_range)
        if cfg.shadow_features == "near":  # the other shadow rows constant 0: the fit gives them weight 0
            keep = np.zeros(n, dtype=bool)
            keep[: len(BASE_CONTEXT_FEATURES)] = True
            keep[len(BASE_CONTEXT_FEATURES) + near_rows()] = True
            ctx[~keep] = 0.0
        feat = np.column_stack([feat, ctx.T])
    hp = np.asarray(hidden_pos, dtype=np.float64).reshape(-1, 2)
    iy, ix = np.divmod(cells, w)
    cx = grid.origin[0] + (ix + 0.5) / grid.cells_per_m
    cy = grid.origin[1] + (iy + 0.5) / grid.cells_per_m
    if not len(hp):
        return feat, (np.zeros(len(cells)) if target == "kernel" else np.zeros(len(cells), dtype=bool))
    d2 = (cx[:, None] - hp[None, :, 0]) ** 2 + (cy[:, None] - hp[None, :, 1]) ** 2
    if target == "kernel":
        return feat, np.minimum(1.0, np.exp(-d2 / (2 * kernel_sigma_m**2)).sum(axis=1))
    return feat, np.any(d2 <= label_radius_m**2, axis=1)
