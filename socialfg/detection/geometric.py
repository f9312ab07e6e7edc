r"""The ``geometric`` detector: range-jump segmentation, circle fitting and leg pairing.

A classic leg detector (the baseline the learned, DR-SPAAM-style detector must beat, issue 3):

1. Segmentation: consecutive rays with returns stay in one segment while
   :math:`|r_i - r_{i+1}| \le` ``jump_base_m`` + ``jump_rel`` :math:`\cdot \min(r_i, r_{i+1})`
   (the threshold grows with range because neighbouring returns drift apart with distance);
   a ray without return always breaks. A 360° scan wraps around (last ray next to the first).
2. Leg candidates: segments of at least ``min_segment_points`` points whose chord (first to last
   point) is at most ``2 * max_leg_radius_m``; each gets a circle (:func:`fit_circles`).
3. People: two legs closer than ``leg_pair_max_m`` form one person at their midpoint; a lone leg
   counts as a person too (its twin may be hidden), placed behind it along the ray.
4. A confidence per person (:func:`leg_quality`), then NMS at ``nms_radius_m``.

Every per-ray and per-segment step is vectorised with numpy; only the leg pairing and NMS loop over
candidates (tens per scan).
"""
from __future__ import annotations

import logging
from typing import Final

import numpy as np
from numpy.typing import NDArray

from socialfg.config import DetectionConfig
from socialfg.detection.base import nms
from socialfg.detection.validate import check_scan
from socialfg.types import Detections, Scan

log = logging.getLogger(__name__)

# Module constants standing in for config fields that DetectionConfig lacks (see the report).
EXPECTED_LEG_RADIUS_M: Final = 0.06  # a leg at 40 cm height; fallback circle radius
LONE_LEG_OFFSET_M: Final = 0.12  # lone leg -> person centre, along the ray (half the leg spacing)
KASA_MIN_POINTS: Final = 4  # fewer points: the algebraic fit is exact or degenerate
RESIDUAL_SIGMA_M: Final = 0.02  # fit residual at which the fit quality drops to exp(-1/2)
POINTS_SCALE: Final = 3.0  # point-count quality 1 - exp(-n / POINTS_SCALE)
PAIR_BASE: Final = 0.7  # a pair scores in [PAIR_BASE, 1]
LONE_WEIGHT: Final = 0.7  # a lone leg scores in [0, LONE_WEIGHT]
POS_SIGMA_M: Final = 0.11  # per-axis sd in ``cov``; HERMES train, 1 cm noise: 2-D RMS error 0.16 m


def segment_scan(scan: Scan, *, jump_base_m: float, jump_rel: float) -> tuple[NDArray, NDArray, NDArray]:
    r"""Split the rays with a return into segments at range jumps (step 1).

    A break sits between rays :math:`i` and :math:`i+1` when either has no return or
    :math:`|r_i - r_{i+1}| >` ``jump_base_m`` + ``jump_rel`` :math:`\cdot \min(r_i, r_{i+1})`.

    Choice: the smaller of the two ranges sets the threshold, so a near object in front of a far
    one is always cut off. When the fan closes a full turn, the last and first rays are neighbours;
    the rays are rotated to start just after a break so that no segment straddles the array ends.

    Args:
        scan: a valid scan (:func:`~socialfg.detection.validate.check_scan`).
        jump_base_m: metres.
        jump_rel: dimensionless, per metre of range.
    Returns:
        ray: (Q,) int64 index of each point's ray, in segment order (Q = rays with a return).
        label: (Q,) int64 segment of each point, 0..S-1, non-decreasing.
        counts: (S,) int64 points per segment.
    """
    r = scan.ranges
    n = len(r)
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    fin = np.isfinite(r)
    r_next = np.roll(r, -1)
    with np.errstate(invalid="ignore"):  # inf - inf where neither ray returns: broken anyway
        jump = np.abs(r - r_next) > jump_base_m + jump_rel * np.minimum(r, r_next)
    brk = ~fin | ~np.roll(fin, -1) | jump  # brk[i]: break between ray i and ray i + 1 (mod n)
    if _full_turn(scan.angles):
        start = (int(np.argmax(brk)) + 1) % n if brk.any() else 0
    else:
        brk[-1] = True
        start = 0
    order = (np.arange(n) + start) % n
    seg = np.concatenate([[0], np.cumsum(brk[order][:-1])])
    keep = fin[order]
    ray = order[keep].astype(np.int64)
    _, label, counts = np.unique(seg[keep], return_inverse=True, return_counts=True)
    return ray, label.astype(np.int64), counts.astype(np.int64)


def fit_circles(points: NDArray, label: NDArray, counts: NDArray, origin: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    r"""One circle per segment: Kasa's algebraic fit, or the mean point pushed back by a leg radius.

    Kasa fit: minimise :math:`\sum_k (x_k^2 + y_k^2 + D x_k + E y_k + F)^2`; centre
    :math:`(-D/2, -E/2)`, radius :math:`\sqrt{(D^2 + E^2)/4 - F}`. Coordinates are centred on the
    segment mean first, which decouples :math:`F` and leaves one 2x2 system per segment, solved in
    closed form for all segments at once.

    Choice: the Kasa fit is used when the segment has at least ``KASA_MIN_POINTS`` points, the 2x2
    system is well conditioned (not collinear) and the centre lies behind the points (a leg is
    convex toward the sensor). Otherwise (2-3 points, or a collinear or concave noisy arc) the
    centre is the mean point pushed ``EXPECTED_LEG_RADIUS_M`` farther along the ray through it,
    with that radius; how badly the points then sit on that circle shows in the residual and so
    in the confidence (a short straight wall piece scores low). The caller rejects radii above
    ``max_leg_radius_m``. (On HERMES, with 1 cm noise, replacing an oversized Kasa circle by the
    fallback instead of rejecting it changed AP at 0.5 m by 0.001.)

    Args:
        points: (Q, 2) float64, metres, world frame, grouped by segment.
        label: (Q,) int64 segment of each point, non-decreasing.
        counts: (S,) int64 points per segment.
        origin: (2,) sensor position, metres, world frame.
    Returns:
        centre: (S, 2) float64, metres, world frame.
        radius: (S,) float64, metres.
        residual: (S,) float64, metres: RMS of (distance to the centre - radius).
    """
    s = len(counts)
    n = counts.astype(np.float64)

    def seg_sum(w: NDArray) -> NDArray:
        return np.bincount(label, weights=w, minlength=s)

    mean = np.column_stack([seg_sum(points[:, 0]), seg_sum(points[:, 1])]) / n[:, None]
    u = points[:, 0] - mean[label, 0]
    v = points[:, 1] - mean[label, 1]
    z = u * u + v * v
    suu, svv, suv = seg_sum(u * u), seg_sum(v * v), seg_sum(u * v)
    suz, svz, sz = seg_sum(u * z), seg_sum(v * z), seg_sum(z)
    det = suu * svv - suv * suv
    scale = (suu + svv) ** 2
    ok = (counts >= KASA_MIN_POINTS) & (det > 1e-6 * scale)
    safe = np.where(ok, det, 1.0)
    d = (-suz * svv + svz * suv) / safe
    e = (-svz * suu + suz * suv) / safe
    f = -sz / n
    r2 = 0.25 * (d * d + e * e) - f
    kasa_c = mean + np.column_stack([-0.5 * d, -0.5 * e])
    ray_dir = mean - origin[None, :]
    ray_dir /= np.maximum(np.hypot(ray_dir[:, 0], ray_dir[:, 1]), 1e-9)[:, None]
    behind = np.sum((kasa_c - mean) * ray_dir, axis=1) > 0.0
    kasa_r = np.sqrt(np.maximum(r2, 0.0))
    ok &= (r2 > 0.0) & behind
    centre = np.where(ok[:, None], kasa_c, mean + EXPECTED_LEG_RADIUS_M * ray_dir)
    radius = np.where(ok, kasa_r, EXPECTED_LEG_RADIUS_M)
    dist = np.hypot(points[:, 0] - centre[label, 0], points[:, 1] - centre[label, 1])
    residual = np.sqrt(seg_sum((dist - radius[label]) ** 2) / n)
    return centre, radius, residual


def leg_quality(residual: NDArray, counts: NDArray) -> NDArray:
    r"""Quality of a leg candidate in [0, 1].

    .. math:: q = \exp\left(-\tfrac12 (\rho / \sigma_\rho)^2\right) \, (1 - e^{-n / n_0})

    with :math:`\rho` the fit residual (m), :math:`\sigma_\rho` = ``RESIDUAL_SIGMA_M`` and
    :math:`n_0` = ``POINTS_SCALE``: a clean arc with many points scores near 1, two points at most
    0.49.

    Args:
        residual: (L,) float64, metres.
        counts: (L,) int64 points per leg.
    Returns:
        (L,) float64.
    """
    fit = np.exp(-0.5 * (residual / RESIDUAL_SIGMA_M) ** 2)
    return fit * (1.0 - np.exp(-counts / POINTS_SCALE))


def pair_legs(centre: NDArray, *, max_dist_m: float) -> tuple[NDArray, NDArray]:
    """Greedy leg pairing: closest pairs first, each leg in at most one pair (step 3).

    Args:
        centre: (L, 2) float64 leg centres, metres.
        max_dist_m: legs closer than this (strictly) may pair.
    Returns:
        pairs: (J, 2) int64 leg indices of each pair.
        lone: (L - 2J,) int64 legs left alone.
    """
    m = len(centre)
    d = np.hypot(centre[:, None, 0] - centre[None, :, 0], centre[:, None, 1] - centre[None, :, 1])
    i, j = np.nonzero(np.triu(d < max_dist_m, k=1))
    order = np.argsort(d[i, j], kind="stable")
    used = np.zeros(m, dtype=bool)
    pairs = []
    for a, b in zip(i[order], j[order]):  # few candidate pairs per scan
        if not (used[a] or used[b]):
            used[a] = used[b] = True
            pairs.append((a, b))
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2), np.flatnonzero(~used).astype(np.int64)


class GeometricDetector:
    """Leg detector from range jumps and circles; implements :class:`~socialfg.detection.base.Detector`.

    Scores (Choice; documented formula): with :math:`q` from :func:`leg_quality`, a pair scores
    ``PAIR_BASE + (1 - PAIR_BASE) * sqrt(q_a q_b)`` and a lone leg ``LONE_WEIGHT * q``, so every
    pair outranks every lone leg (two legs at a plausible spacing are much rarer in clutter).
    Positions: a pair at the midpoint of its leg centres; a lone leg ``LONE_LEG_OFFSET_M`` farther
    along the ray through its centre, because its twin is most often hidden right behind it.
    """

    def __init__(self, cfg: DetectionConfig) -> None:
        self.cfg = cfg

    def reset(self) -> None:
        """Nothing to forget: each scan is processed on its own."""

    def detect(self, scan: Scan) -> Detections:
        """People in ``scan`` (never reads ``scan.hit_agent``).

        Args:
            scan: the scan.
        Returns:
            Detections, world frame, sorted by descending score, ``vel`` 0, ``cov`` =
            ``POS_SIGMA_M**2 * I``, ``track_id`` -1.
        Raises:
            ShapeError: invalid ranges (:func:`~socialfg.detection.validate.check_scan`).
        """
        check_scan(scan)
        cfg = self.cfg
        pos, score = self._people(scan, cfg)
        keep = nms(pos, score, radius_m=cfg.nms_radius_m)
        pos, score = pos[keep], score[keep]
        m = len(keep)
        cov = np.broadcast_to(np.eye(2) * POS_SIGMA_M**2, (m, 2, 2)).copy()
        return Detections(scan.t, pos, np.zeros((m, 2)), cov, score, np.full(m, -1, dtype=np.int64))

    @staticmethod
    def _people(scan: Scan, cfg: DetectionConfig) -> tuple[NDArray, NDArray]:
        """(P, 2) person positions and (P,) scores before NMS."""
        empty = (np.zeros((0, 2)), np.zeros(0))
        ray, label, counts = segment_scan(scan, jump_base_m=cfg.jump_base_m, jump_rel=cfg.jump_rel)
        if len(counts) == 0:
            return empty
        origin = scan.pose[:2]
        a = scan.angles[ray] + scan.pose[2]
        rr = scan.ranges[ray]
        points = np.column_stack([origin[0] + rr * np.cos(a), origin[1] + rr * np.sin(a)])
        # Step 2: plausible legs by size, before fitting (cheap and removes walls early).
        first = np.cumsum(counts) - counts
        last = first + counts - 1
        chord = np.hypot(*(points[last] - points[first]).T)
        cand = (counts >= cfg.min_segment_points) & (chord <= 2.0 * cfg.max_leg_radius_m)
        if not cand.any():
            return empty
        sel = cand[label]
        _, sub_label = np.unique(label[sel], return_inverse=True)
        centre, radius, residual = fit_circles(points[sel], sub_label.astype(np.int64), counts[cand], origin)
        legs = radius <= cfg.max_leg_radius_m
        centre, residual, n_pts = centre[legs], residual[legs], counts[cand][legs]
        q = leg_quality(residual, n_pts)
        # Step 3: pairs and lone legs.
        pairs, lone = pair_legs(centre, max_dist_m=cfg.leg_pair_max_m)
        pair_pos = 0.5 * (centre[pairs[:, 0]] + centre[pairs[:, 1]])
        pair_score = PAIR_BASE + (1.0 - PAIR_BASE) * np.sqrt(q[pairs[:, 0]] * q[pairs[:, 1]])
        ray_dir = centre[lone] - origin[None, :]
        ray_dir /= np.maximum(np.hypot(ray_dir[:, 0], ray_dir[:, 1]), 1e-9)[:, None]
        lone_pos = centre[lone] + LONE_LEG_OFFSET_M * ray_dir
        lone_score = LONE_WEIGHT * q[lone]
        return np.concatenate([pair_pos, lone_pos]), np.concatenate([pair_score, lone_score])


def _full_turn(angles: NDArray) -> bool:
    """Whether evenly spaced ``angles`` (rad) close a full turn (the last ray neighbours the first)."""
    n = len(angles)
    if n < 2:
        return False
    step = (angles[-1] - angles[0]) / (n - 1)
    return bool(abs(abs(step) * n - 2.0 * np.pi) < 1e-6)
