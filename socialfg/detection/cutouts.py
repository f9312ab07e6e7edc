"""DR-SPAAM-style per-point cutouts of a 2-D scan (numpy only).

Jia et al. 2020 (DR-SPAAM), after Beyer et al. 2018 (DROW): every point of the scan is described by
the ranges around it, resampled over a window of *fixed metric width* (so a person looks the same
near and far), centred on the point's range and clipped in depth. The cutouts are the input of the
1-D CNN in :mod:`socialfg.detection.learned`.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def _layout(angles: NDArray) -> tuple[float, float, bool]:
    """First angle, step (rad) and whether the evenly spaced fan closes a full turn."""
    r = len(angles)
    step = float((angles[-1] - angles[0]) / (r - 1)) if r > 1 else 2.0 * np.pi
    return float(angles[0]), step, abs(step * r - 2.0 * np.pi) < 1e-9 * max(r, 1)


def cutout_half_angle(ranges: NDArray, *, window_m: float) -> NDArray:
    r"""Half the angle a window of ``window_m`` metres spans at distance r: :math:`\arctan(w / 2r)`.

    Args:
        ranges: (N,) float64, metres (finite, > 0).
        window_m: metres.
    Returns:
        (N,) float64, radians.
    """
    return np.arctan(0.5 * window_m / np.asarray(ranges, dtype=np.float64))


def make_cutouts(angles: NDArray, ranges: NDArray, *, window_m: float, n_points: int,
                 depth_m: float) -> tuple[NDArray, NDArray]:
    r"""One normalised cutout per point with a return.

    For the point of ray i at range :math:`r_i` the window spans the angles
    :math:`\phi_i + \delta`, :math:`\delta \in [-\alpha_i, \alpha_i]`,
    :math:`\alpha_i = \arctan(w / 2 r_i)` (a chord of width w at distance :math:`r_i`), sampled at
    ``n_points`` evenly spaced :math:`\delta` (``np.linspace(-a, a, n_points)``). Each sample takes the
    range :math:`r` of the nearest ray and becomes :math:`\mathrm{clip}(r - r_i, -d, d) / d`
    with :math:`d` = ``depth_m``, so the cutout lies in [-1, 1] and a flat wall facing the robot is ~0.

    Choice: nearest-ray resampling (DROW's reference code also picks rays, it does not
    interpolate across depth edges, which would invent points between a leg and the background).
    A ray without a return (``inf``) counts as :math:`r_i + d` (far background: +1 after
    normalisation); samples that fall outside a fan narrower than 360° count the same. On a full
    360° scan the window wraps around the first/last ray.

    Args:
        angles: (R,) float64, evenly spaced ray angles, radians, robot frame.
        ranges: (R,) float64, metres; ``inf`` = no return (NaN must be rejected before).
        window_m: window width, metres (paper DR-SPAAM: ~1 m; config ``cutout_window_m``).
        n_points: samples per cutout (config ``cutout_points``).
        depth_m: clipping depth, metres (config ``cutout_depth_m``).
    Returns:
        idx: (N,) int64, the rays with a finite return, ascending.
        cut: (N, n_points) float32 in [-1, 1].
    """
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    ranges = np.asarray(ranges, dtype=np.float64).reshape(-1)
    n_rays = len(angles)
    idx = np.flatnonzero(np.isfinite(ranges)).astype(np.int64)
    if len(idx) == 0:
        return idx, np.zeros((0, n_points), dtype=np.float32)
    a0, step, full = _layout(angles)
    r = ranges[idx]
    half = cutout_half_angle(r, window_m=window_m)
    frac = np.linspace(-1.0, 1.0, n_points)
    # Sample positions in units of rays, relative to the point's own ray.
    offs = (half / step)[:, None] * frac[None, :]  # (N, n_points)
    j = idx[:, None] + np.rint(offs).astype(np.int64)
    if full:
        j = np.mod(j, n_rays)
        outside = np.zeros(j.shape, dtype=bool)
    else:
        outside = (j < 0) | (j >= n_rays)
        j = np.clip(j, 0, n_rays - 1)
    sampled = ranges[j]
    far = ~np.isfinite(sampled) | outside
    diff = np.where(far, depth_m, sampled - r[:, None])
    cut = np.clip(diff, -depth_m, depth_m) / depth_m
    return idx, cut.astype(np.float32)


def point_xy(angles: NDArray, ranges: NDArray, idx: NDArray) -> NDArray:
    """Robot-frame end points of the rays ``idx``.

    Args:
        angles: (R,) float64, radians, robot frame.
        ranges: (R,) float64, metres.
        idx: (N,) int64 ray indices (finite ranges).
    Returns:
        (N, 2) float64, metres, robot frame (x forward, y left).
    """
    a = np.asarray(angles, dtype=np.float64)[idx]
    r = np.asarray(ranges, dtype=np.float64)[idx]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def to_polar_frame(delta: NDArray, phi: NDArray) -> NDArray:
    """Express robot-frame vectors in each point's polar frame: (along the ray, across it, CCW).

    Args:
        delta: (N, 2) float64, metres, robot frame.
        phi: (N,) float64, ray angles, radians, robot frame.
    Returns:
        (N, 2) float64, metres: ``[delta . u, delta . u_perp]`` with ``u = (cos phi, sin phi)``.
    """
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * delta[:, 0] + s * delta[:, 1], -s * delta[:, 0] + c * delta[:, 1]], axis=1)


def from_polar_frame(offset: NDArray, phi: NDArray) -> NDArray:
    """Inverse of :func:`to_polar_frame`: (along, across) offsets back to robot-frame vectors (N, 2)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * offset[:, 0] - s * offset[:, 1], s * offset[:, 0] + c * offset[:, 1]], axis=1)
