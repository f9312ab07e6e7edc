r"""Noise models of the socialfg graph, built once from :class:`GraphConfig` and named by role.

- :func:`detection_noise`: a detected position, isotropic 2-D, wrapped in a robust m-estimator
  (Huber or Cauchy) so that a wrong association does not drag a track;
- :func:`motion_noise`: the white-noise-on-acceleration (WNOA) covariance of one (position,
  velocity) step;
- :func:`tie_floor_noise`: the broad Gaussian floor under a tie factor, so regions where the tie
  histogram is empty still have a gradient.

Every sigma is whitened by gtsam: a factor's error is :math:`\tfrac12 \|\Sigma^{-1/2} r\|^2`,
and the m-estimator thresholds are in these whitened units (sigmas).
"""
from __future__ import annotations

import math

import gtsam
import numpy as np
from numpy.typing import NDArray

from socialfg.errors import InputError
from socialfg.graph.config import GraphConfig


def detection_noise(cfg: GraphConfig) -> gtsam.noiseModel.Base:
    r"""A detected position: :math:`\sigma = ` ``cfg.detection_sigma_m`` (metres) on x and y, robust.

    Huber: quadratic within ``cfg.robust_k`` sigmas, linear beyond. Cauchy:
    :math:`\rho(r) = \tfrac{k^2}{2}\log(1 + r^2/k^2)`, so far outliers have almost no pull.
    ``cfg.robust == "none"`` returns the plain isotropic Gaussian (ablation).

    Returns:
        A gtsam noise model of dimension 2 (``noiseModel.Robust`` unless ``robust == "none"``).
    """
    base = gtsam.noiseModel.Isotropic.Sigma(2, cfg.detection_sigma_m)
    if cfg.robust == "none":
        return base
    if cfg.robust == "huber":
        estimator = gtsam.noiseModel.mEstimator.Huber.Create(cfg.robust_k)
    elif cfg.robust == "cauchy":
        estimator = gtsam.noiseModel.mEstimator.Cauchy.Create(cfg.robust_k)
    else:  # GraphConfig rejects other values; this guards a hand-built object
        raise InputError(f"config key 'graph.robust': expected 'huber', 'cauchy' or 'none', found {cfg.robust!r}")
    return gtsam.noiseModel.Robust.Create(estimator, base)


def motion_psd(cfg: GraphConfig) -> NDArray[np.float64]:
    """The WNOA power spectral density per axis, (2,) float64, m^2/s^3: the ``q_psd_diag`` argument
    of gtsam's ``WnoaMotionFactorPoint2``."""
    return np.full(2, cfg.motion_qc, dtype=np.float64)


def wnoa_covariance(qc: float, dt: float) -> NDArray[np.float64]:
    r"""White-noise-on-acceleration covariance of a 2-D (position, velocity) step of length ``dt``.

    .. math::
        Q(\Delta t) = q_c \begin{bmatrix} \tfrac{\Delta t^3}{3} I_2 & \tfrac{\Delta t^2}{2} I_2 \\
        \tfrac{\Delta t^2}{2} I_2 & \Delta t\, I_2 \end{bmatrix}

    (Barfoot, *State Estimation for Robotics*, 2017, §3.4; Bar-Shalom et al. 2001, §6.2.2), the
    covariance of :math:`[p_{k+1} - p_k - \Delta t\, v_k;\ v_{k+1} - v_k]`, block order
    position then velocity, the same as gtsam's ``WnoaMotionFactorPoint2`` error.

    Args:
        qc: power spectral density of the acceleration, m^2/s^3, > 0.
        dt: step length, seconds, > 0.
    Returns:
        (4, 4) float64, symmetric positive definite; units m^2, m^2/s, m^2/s^2.
    Raises:
        InputError: ``qc`` or ``dt`` not finite and positive.
    """
    if not (math.isfinite(qc) and qc > 0):
        raise InputError(f"wnoa_covariance: qc must be finite and > 0, found {qc!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"wnoa_covariance: dt must be finite and > 0 seconds, found {dt!r}")
    q1 = qc * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    return np.kron(q1, np.eye(2))


def motion_noise(cfg: GraphConfig, dt: float) -> gtsam.noiseModel.Gaussian:
    """The WNOA noise model of one step ``dt`` (seconds) with ``qc = cfg.motion_qc``: see
    :func:`wnoa_covariance`. gtsam's ``WnoaMotionFactorPoint2`` builds this same model itself from
    :func:`motion_psd` and the two states' times; this one serves factors that take a noise model
    (a linear constant-velocity factor, a custom motion variant) and the tests.

    Returns:
        ``noiseModel.Gaussian`` of dimension 4, block order (position, velocity).
    """
    return gtsam.noiseModel.Gaussian.Covariance(wnoa_covariance(cfg.motion_qc, dt))


def tie_floor_noise(cfg: GraphConfig) -> gtsam.noiseModel.Isotropic:
    """The broad isotropic 2-D Gaussian floor under a tie factor, sigma ``cfg.tie_floor_sigma_m``
    (metres).

    Choice: 2 m by default, broad against the 0.25 m tie-histogram bins yet well inside
    ``ties.r_max_m`` (5 m), so it only matters where the histogram is empty.
    """
    return gtsam.noiseModel.Isotropic.Sigma(2, cfg.tie_floor_sigma_m)
