r"""Linear Kalman filter for point targets in the plane, batched over K tracks.

The paper couples its person detector to "a Const-Acceleration Kalman-Filter to track multiple
targets" (§Implementation Details). Two motion models share one state layout, derivative-major
and axis-minor, so the first four components always mean the same thing:

- ``ca`` (constant acceleration, the paper's): :math:`s = (x, y, v_x, v_y, a_x, a_y)`, n = 6;
- ``cv`` (constant velocity, for ablations): :math:`s = (x, y, v_x, v_y)`, n = 4.

Per axis the transition and process noise are the standard continuous-time models discretised
exactly over a step :math:`\Delta t` (Bar-Shalom, Li and Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, 2001, §6.2.2 "continuous white noise acceleration" and
§6.2.3 "continuous Wiener process acceleration"); the 2-D matrices are their Kronecker products
with :math:`I_2`. The measurement is the position only, :math:`z = H s + w`,
:math:`H = [I_2\ 0]`, :math:`w \sim \mathcal N(0, R)`.

Every function takes stacks: ``x`` (K, n), ``P`` (K, n, n); K may be 0.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import ConfigError, ShapeError

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def _cwpa_1d(dt: float) -> tuple[FloatArray, FloatArray]:
    r"""One axis of the constant-acceleration model (position, velocity, acceleration).

    .. math::
        F_1 = \begin{bmatrix} 1 & \Delta t & \Delta t^2/2 \\ 0 & 1 & \Delta t \\ 0 & 0 & 1
        \end{bmatrix},\qquad
        Q_1 / q = \begin{bmatrix} \Delta t^5/20 & \Delta t^4/8 & \Delta t^3/6 \\
        \Delta t^4/8 & \Delta t^3/3 & \Delta t^2/2 \\ \Delta t^3/6 & \Delta t^2/2 & \Delta t
        \end{bmatrix}

    (white-noise jerk of power spectral density q, m²/s⁵; Bar-Shalom et al. 2001, §6.2.3).
    """
    f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    d2, d3, d4, d5 = dt**2, dt**3, dt**4, dt**5
    q = np.array([[d5 / 20, d4 / 8, d3 / 6], [d4 / 8, d3 / 3, d2 / 2], [d3 / 6, d2 / 2, dt]])
    return f, q


def _cwna_1d(dt: float) -> tuple[FloatArray, FloatArray]:
    r"""One axis of the constant-velocity model (position, velocity).

    .. math::
        F_1 = \begin{bmatrix} 1 & \Delta t \\ 0 & 1 \end{bmatrix},\qquad
        Q_1 / q = \begin{bmatrix} \Delta t^3/3 & \Delta t^2/2 \\ \Delta t^2/2 & \Delta t \end{bmatrix}

    (white-noise acceleration of power spectral density q, m²/s³; Bar-Shalom et al. 2001, §6.2.2).
    """
    f = np.array([[1.0, dt], [0.0, 1.0]])
    q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    return f, q


_I2 = np.eye(2)


@dataclass(frozen=True, slots=True)
class MotionModel:
    """A planar linear motion model: its name and state size (``ca``: 6, ``cv``: 4)."""

    name: str

    def __post_init__(self) -> None:
        if self.name not in ("ca", "cv"):
            raise ConfigError(f"motion model: expected 'ca' or 'cv', found {self.name!r}")

    @property
    def ndim(self) -> int:
        return 6 if self.name == "ca" else 4

    def transition(self, dt: float) -> FloatArray:
        """(n, n) state transition matrix F over ``dt`` seconds (see the module docstring)."""
        f1, _ = (_cwpa_1d if self.name == "ca" else _cwna_1d)(float(dt))
        return np.kron(f1, _I2)

    def process_noise(self, dt: float, q: float) -> FloatArray:
        r"""(n, n) process noise :math:`Q = Q_1(\Delta t)\, q \otimes I_2`.

        Args:
            dt: seconds, >= 0.
            q: power spectral density of the driving white noise: jerk (m²/s⁵) for ``ca``,
                acceleration (m²/s³) for ``cv``.
        """
        _, q1 = (_cwpa_1d if self.name == "ca" else _cwna_1d)(float(dt))
        return np.kron(q1 * float(q), _I2)


def predict(x: FloatArray, P: FloatArray, dt: float, *, model: MotionModel,
            q: float) -> tuple[FloatArray, FloatArray]:
    r"""Kalman prediction :math:`\hat s^- = F \hat s`, :math:`P^- = F P F^\top + Q`.

    Args:
        x: (K, n) float64 states.
        P: (K, n, n) float64 covariances.
        dt: seconds, the same for every track.
        model: the motion model (n must match).
        q: process noise spectral density (see :meth:`MotionModel.process_noise`).
    Returns:
        ``(x, P)`` predicted, new arrays of the same shapes.
    """
    n = model.ndim
    if x.ndim != 2 or x.shape[1] != n or P.shape != (len(x), n, n):
        raise ShapeError(f"predict: expected x (K, {n}) and P (K, {n}, {n}), found {x.shape} and {P.shape}")
    F = model.transition(dt)
    Q = model.process_noise(dt, q)
    x_new = x @ F.T
    P_new = F @ P @ F.T + Q
    return x_new, P_new


def update(x: FloatArray, P: FloatArray, z: FloatArray,
           R: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    r"""Kalman update with a position measurement, :math:`H = [I_2\ 0]`.

    .. math::
        \nu = z - H \hat s^-,\quad S = H P^- H^\top + R,\quad K = P^- H^\top S^{-1},\\
        \hat s = \hat s^- + K \nu,\quad P = P^- - K S K^\top

    (the symmetric form of :math:`(I - KH) P^-`; the result is re-symmetrised against round-off).

    Args:
        x: (K, n) float64 predicted states.
        P: (K, n, n) float64 predicted covariances.
        z: (K, 2) float64 measured positions, metres.
        R: (2, 2) or (K, 2, 2) float64 measurement covariance, m².
    Returns:
        ``(x, P, innovation (K, 2), S (K, 2, 2))``.
    """
    z = np.asarray(z, dtype=np.float64)
    if z.shape != (len(x), 2):
        raise ShapeError(f"update: expected z ({len(x)}, 2), found {z.shape}")
    nu = z - x[:, :2]
    S = P[:, :2, :2] + R
    PHt = P[:, :, :2]  # (K, n, 2) = P H^T
    gain = PHt @ np.linalg.inv(S)  # (K, n, 2)
    x_new = x + np.einsum("kij,kj->ki", gain, nu)
    P_new = P - gain @ np.swapaxes(PHt, 1, 2)  # K S K^T = K (H P)
    P_new = 0.5 * (P_new + np.swapaxes(P_new, 1, 2))
    return x_new, P_new, nu, S


def mahalanobis_sq(pred_pos: FloatArray, S: FloatArray, det_pos: FloatArray) -> FloatArray:
    r"""Squared Mahalanobis distance of every detection to every track's predicted position.

    .. math:: d^2_{km} = (z_m - H\hat s_k^-)^\top S_k^{-1} (z_m - H\hat s_k^-)

    Args:
        pred_pos: (K, 2) float64, metres, predicted positions :math:`H \hat s^-`.
        S: (K, 2, 2) float64, m², innovation covariances :math:`H P^- H^\top + R`.
        det_pos: (M, 2) float64, metres, detections.
    Returns:
        (K, M) float64, dimensionless (chi-square with 2 dof under the model).
    """
    d = det_pos[None, :, :] - pred_pos[:, None, :]  # (K, M, 2)
    s_inv = np.linalg.inv(S) if len(S) else np.zeros((0, 2, 2))
    return np.einsum("kmi,kij,kmj->km", d, s_inv, d)
