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
                 depth_m: float, sample_ranges: NDArray | None = None) -> tuple[NDArray, NDArray]:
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
        sample_ranges: (R,) ranges to sample the window from instead of ``ranges`` (the centre
            point and window stay those of ``ranges``): the previous scan aligned to these rays, for
            the temporal channel (:func:`temporal_cutouts`).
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
    sampled = (ranges if sample_ranges is None else np.asarray(sample_ranges, dtype=np.float64).reshape(-1))[j]
    far = ~np.isfinite(sampled) | outside
    diff = np.where(far, depth_m, sampled - r[:, None])
    cut = np.clip(diff, -depth_m, depth_m) / depth_m
    return idx, cut.astype(np.float32)


def aligned_ranges(prev_pose: NDArray, prev_angles: NDArray, prev_ranges: NDArray, pose: NDArray,
                   angles: NDArray) -> NDArray:
    """The previous scan's returns as the current rays would have seen them: each previous return
    is put in the world with its pose, then in the current laser frame, and binned to the nearest
    current ray; a ray keeps its nearest return (what occludes), ``inf`` where none fell.

    Choice: a point re-projection, not a ray cast of the previous scan's surfaces: a return seen
    before but hidden now still lands in its ray (nearest wins). With a still scanner it is the
    previous scan itself (up to binning).

    Args:
        prev_pose, pose: (3,) laser poses in the world (x, y m; theta rad).
        prev_angles, prev_ranges: the previous scan (``inf`` = no return).
        angles: (R,) evenly spaced current ray angles.
    Returns:
        (R,) float64 ranges, metres.
    """
    angles = np.asarray(angles, dtype=np.float64)
    out = np.full(len(angles), np.inf)
    pr = np.asarray(prev_ranges, dtype=np.float64)
    ok = np.isfinite(pr)
    if not ok.any() or len(angles) == 0:
        return out
    a = np.asarray(prev_angles, dtype=np.float64)[ok] + prev_pose[2]
    wx, wy = prev_pose[0] + pr[ok] * np.cos(a), prev_pose[1] + pr[ok] * np.sin(a)
    dx, dy = wx - pose[0], wy - pose[1]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    r = np.hypot(lx, ly)
    a0, step, full = _layout(angles)
    rel = np.mod(np.arctan2(ly, lx) - a0, 2.0 * np.pi)  # [0, 2 pi) from the first ray
    j = np.rint(rel / step).astype(np.int64)
    if full:
        j = np.mod(j, len(angles))
        keep = np.ones(len(j), dtype=bool)
    else:
        keep = j < len(angles)
        # a point just before the first ray wraps to ~2 pi: round it back to ray 0 if within half a step
        back = (rel > 2.0 * np.pi - 0.5 * step)
        j = np.where(back, 0, j)
        keep |= back
    j, r = j[keep], r[keep]
    np.minimum.at(out, j, r)
    return out


def temporal_cutouts(angles: NDArray, ranges: NDArray, prev_aligned: NDArray, *, window_m: float,
                     n_points: int, depth_m: float) -> tuple[NDArray, NDArray]:
    """Two-channel cutouts: the current scan's and, over the same window around each current point,
    the previous scan's (aligned, :func:`aligned_ranges`). A still object looks the same in both; a
    walking leg does not: the temporal evidence DR-SPAAM gets from its memory, given to the network
    directly.

    Returns:
        idx: (N,) int64 rays with a return; cut: (N, 2, n_points) float32 in [-1, 1].
    """
    idx, now = make_cutouts(angles, ranges, window_m=window_m, n_points=n_points, depth_m=depth_m)
    _, before = make_cutouts(angles, ranges, window_m=window_m, n_points=n_points, depth_m=depth_m,
                             sample_ranges=prev_aligned)
    return idx, np.stack([now, before], axis=1)


def scan_cutouts(scan, cfg, *, previous=None) -> tuple[NDArray, NDArray]:
    """The cutouts the network reads for one scan: :func:`make_cutouts`, or with ``previous`` (a
    temporal network) :func:`temporal_cutouts` with that scan aligned to this one's rays.

    Args:
        scan: the :class:`~socialfg.types.Scan`; previous: the scan before it, or None.
        cfg: the cutout settings (``cutout_window_m``, ``cutout_points``, ``cutout_depth_m`` of a
            ``DetectionConfig``).
    """
    kw = dict(window_m=cfg.cutout_window_m, n_points=cfg.cutout_points, depth_m=cfg.cutout_depth_m)
    if previous is None:
        return make_cutouts(scan.angles, scan.ranges, **kw)
    before = aligned_ranges(previous.pose, previous.angles, previous.ranges, scan.pose, scan.angles)
    return temporal_cutouts(scan.angles, scan.ranges, before, **kw)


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
