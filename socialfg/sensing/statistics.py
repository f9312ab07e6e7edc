"""Scan statistics that compare simulated with real 2-D LiDAR scans, and two-sample distances.

What a detector sees of a scan is its segments: runs of neighbouring returns without a range
jump. Their widths and point counts, the jumps between neighbouring returns and the share of rays
without a return tell a simulated scan from a real one (:func:`scan_statistics`), but they mix the
sensor with the scene (a corridor has other segments than a lab). Three more isolate the sensor:
second differences of the range along a surface (its noise, :func:`noise_by_range`), isolated
dropouts (one missing ray inside a surface; by incidence angle in :func:`dropout_by_incidence`)
and veil points (a lone return inside a clean depth edge, what mixed pixels leave). Two samples of
a statistic are compared by the Wasserstein-1 distance (:func:`wasserstein1`, in the statistic's
unit) and the two-sample Kolmogorov-Smirnov statistic (:func:`ks_statistic`, unitless). numpy only.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import InputError
from socialfg.types import Scan

#: Segment break: neighbouring returns further apart than this (metres) start a new segment. The
#: 0.13 m of the leg_tracker annotation's cluster linking distance (data/real-scans/leg_tracker).
JUMP_M: Final = 0.13
#: Segments and jumps are counted only within this range (metres): the paper's 8 m LiDAR range,
#: so that a longer-range real scanner and the simulator are compared on the same band.
MAX_RANGE_M: Final = 8.0

#: Veil points are counted only at clean edges: between two runs of at least this many returns
#: (walls, furniture, not a leg among legs) ...
VEIL_MIN_RUN: Final = 4
#: ... whose ranges differ by more than this (metres), so the edge is a real depth step.
VEIL_MIN_GAP_M: Final = 0.5
#: Incidence of a ray from its neighbours (:func:`dropout_by_incidence`): their chord must be
#: shorter than this (metres) and the next rays out must lie within ``COLLINEAR_TOL_M`` of it.
CHORD_MAX_M: Final = 0.5
COLLINEAR_TOL_M: Final = 0.02

STATISTICS: Final = ("segment_width_m", "points_per_segment", "range_jump_m", "no_return_frac",
                      "second_difference_m", "isolated_dropout_frac", "veil_point_frac")


@dataclass(frozen=True, slots=True)
class ScanStatistics:
    """Pooled statistics of a set of scans (each a 1-D float64 sample).

    Attributes:
        segment_width_m: distance between the end points of each segment of >= 2 points, metres.
        points_per_segment: number of returns of each segment (single points included).
        range_jump_m: ``|r[i+1] - r[i]|`` between neighbouring rays that both returned, metres.
        no_return_frac: per scan, the fraction of rays without a return.
        second_difference_m: ``r[i-1] - 2 r[i] + r[i+1]`` of three neighbouring returns on one
            surface (all within range, ``|.| <= jump``), metres: the range noise (std ``sqrt(6)`` x).
        isolated_dropout_frac: per scan, among rays whose two neighbours returned and agree
            (``|r[i+1] - r[i-1]| <= jump``), the fraction without a return.
        veil_point_frac: per scan with a clean edge (:func:`edge_veils`), the fraction of its
            clean edges that carry a veil point.
    """

    segment_width_m: NDArray
    points_per_segment: NDArray
    range_jump_m: NDArray
    no_return_frac: NDArray
    second_difference_m: NDArray
    isolated_dropout_frac: NDArray
    veil_point_frac: NDArray

    def get(self, name: str) -> NDArray:
        """The sample named ``name`` (one of :data:`STATISTICS`)."""
        if name not in STATISTICS:
            raise InputError(f"unknown scan statistic {name!r}; expected one of {', '.join(STATISTICS)}")
        return getattr(self, name)


def scan_segments(ranges: NDArray, angles: NDArray, *, jump_m: float = JUMP_M,
                  max_range_m: float = MAX_RANGE_M) -> tuple[NDArray, NDArray]:
    """Split one scan into segments and measure each: point count and end-to-end width.

    A segment is a maximal run of consecutive rays that all returned (finite range) with
    ``|r[i+1] - r[i]| <= jump_m``; a ray without a return ends a segment. Segments with a point
    beyond ``max_range_m`` are dropped whole (not cut), so a far wall does not leave a stub.
    Choice: the fan is not wrapped around at its seam even for a 360° scan (a segment crossing
    the first ray counts as two); for the 270° real scanner there is no seam.

    Args:
        ranges: (R,) metres, ``inf`` = no return.
        angles: (R,) radians, in ray order.
        jump_m: segment break threshold, metres.
        max_range_m: metres.
    Returns:
        n_points: (G,) int64 points of each kept segment; width: (G,) float64 metres, the distance
        between its first and last point (0 for a single point).
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape:
        raise InputError(f"scan_segments: {len(r)} ranges but {len(a)} angles")
    ok = np.isfinite(r)
    with np.errstate(invalid="ignore"):
        linked = ok[:-1] & ok[1:] & (np.abs(np.diff(r)) <= jump_m)
    # A segment starts at every valid ray not linked to its predecessor.
    start = ok & ~np.r_[False, linked]
    seg = np.cumsum(start) - 1  # segment index of each ray (valid rays only are used)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    sid = seg[idx]
    n = np.bincount(sid)
    first = idx[np.r_[0, np.cumsum(n)[:-1]]]
    last = idx[np.cumsum(n) - 1]
    far = np.bincount(sid, weights=(r[idx] > max_range_m).astype(np.float64)) > 0
    rr = np.where(ok, r, 0.0)  # inf * cos(pi/2) would be NaN
    p = np.column_stack([rr * np.cos(a), rr * np.sin(a)])
    width = np.hypot(*(p[last] - p[first]).T)
    keep = ~far
    return n[keep].astype(np.int64), width[keep]


def range_jumps(ranges: NDArray, *, max_range_m: float = MAX_RANGE_M) -> NDArray:
    """``|r[i+1] - r[i]|`` for each pair of neighbouring rays that both returned within range (m)."""
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    ok = np.isfinite(r) & (r <= max_range_m)
    both = ok[:-1] & ok[1:]
    return np.abs(np.diff(np.where(ok, r, 0.0)))[both]


def second_differences(ranges: NDArray, *, jump_m: float = JUMP_M,
                       max_range_m: float = MAX_RANGE_M) -> tuple[NDArray, NDArray]:
    r"""Second differences :math:`r_{i-1} - 2 r_i + r_{i+1}` along surfaces, and the middle range.

    Three neighbouring returns within ``max_range_m`` whose second difference is at most
    ``jump_m`` (so on one surface, not across an edge). On a surface that is locally straight in
    range, i.i.d. noise of std :math:`\sigma` gives a second difference of std
    :math:`\sqrt{6}\,\sigma`; the surface's own curvature adds :math:`\approx r\,\delta\theta^2`
    (0.1 mm at 3 m and 0.35°), negligible except at grazing incidence.

    Returns:
        d2: (D,) metres; r: (D,) metres, the middle return's range.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    ok = np.isfinite(r) & (r <= max_range_m)
    rr = np.where(ok, r, 0.0)
    d2 = rr[:-2] - 2.0 * rr[1:-1] + rr[2:]
    keep = ok[:-2] & ok[1:-1] & ok[2:] & (np.abs(d2) <= jump_m)
    return d2[keep], rr[1:-1][keep]


def isolated_dropouts(ranges: NDArray, *, jump_m: float = JUMP_M) -> tuple[int, int]:
    """(missing, candidates): rays whose neighbours both returned and agree within ``jump_m``.

    Such a ray lies inside one surface, so a missing return there is a dropout of the sensor, not
    open space or an edge.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    ok = np.isfinite(r)
    rr = np.where(ok, r, 0.0)
    cand = ok[:-2] & ok[2:] & (np.abs(rr[2:] - rr[:-2]) <= jump_m)
    return int(np.sum(cand & ~ok[1:-1])), int(np.sum(cand))


def _run_lengths(ok: NDArray, linked: NDArray) -> NDArray:
    """(R,) length of the run of linked valid rays each ray belongs to (0 for an invalid ray)."""
    start = np.r_[True, ~linked]
    run = np.cumsum(start) - 1
    length = np.bincount(run, weights=ok.astype(np.float64))[run]
    return np.where(ok, length, 0.0)


def edge_veils(ranges: NDArray, *, jump_m: float = JUMP_M, max_range_m: float = MAX_RANGE_M,
               min_run: int = VEIL_MIN_RUN, min_gap_m: float = VEIL_MIN_GAP_M) -> tuple[int, int]:
    """(veiled, clean): depth edges between two runs of >= ``min_run`` returns, more than ``min_gap_m``
    apart, with / without a single return strictly between the two sides.

    A run is a maximal set of neighbouring returns within ``max_range_m`` linked by jumps of at
    most ``jump_m``. Choice: only such clean edges count, because in a crowd a leg seen by one ray
    between a nearer leg and the wall looks like a veil point too; between two long runs (wall,
    furniture) a lone point in the gap is a mixed pixel. The veiled share estimates the mixed-pixel
    probability (a little below it: a mixed point within ``jump_m`` of a side joins that side).
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    ok = np.isfinite(r) & (r <= max_range_m)
    rr = np.where(ok, r, 0.0)
    linked = ok[:-1] & ok[1:] & (np.abs(np.diff(rr)) <= jump_m)
    n = _run_lengths(ok, linked)
    long = n >= min_run
    clean = long[:-1] & long[1:] & (np.abs(np.diff(rr)) > min_gap_m)
    a, b, c = rr[:-2], rr[1:-1], rr[2:]
    veiled = ((n[1:-1] == 1) & long[:-2] & long[2:] & (np.abs(c - a) > min_gap_m)
              & (np.minimum(a, c) < b) & (b < np.maximum(a, c)))
    return int(np.sum(veiled)), int(np.sum(clean))


def dropout_by_incidence(scans: Iterable[Scan], edges_deg: NDArray, *,
                         max_range_m: float = MAX_RANGE_M) -> tuple[NDArray, NDArray]:
    """Isolated-dropout rate by incidence angle, the angle estimated from each ray's neighbours.

    For ray ``i`` with rays ``i-2 .. i+2`` (but ``i``) returning within range: the chord from
    point ``i-1`` to ``i+1`` is the surface, if shorter than :data:`CHORD_MAX_M` and with points
    ``i-2`` and ``i+2`` within :data:`COLLINEAR_TOL_M` of its line; the incidence is the angle
    between ray ``i`` and the chord's normal. A ray without a return there is a dropout on a
    surface of known incidence. Choice: a long run of missing rays leaves no neighbours and is not
    counted, so a sensor that loses whole grazing walls reads low here; the estimator is the same
    for simulated and real scans, which is what a comparison needs.

    Args:
        scans: scans in the sensor frame (angles relative to the sensor).
        edges_deg: (B+1,) incidence bin edges, degrees in [0, 90].
    Returns:
        n: (B,) int64 rays per bin; rate: (B,) dropout fraction per bin (NaN where n is 0).
    """
    edges = np.asarray(edges_deg, dtype=np.float64)
    n = np.zeros(len(edges) - 1)
    k = np.zeros(len(edges) - 1)
    for scan in scans:
        r, a = scan.ranges, scan.angles
        ok = np.isfinite(r) & (r <= max_range_m)
        rr = np.where(ok, r, 0.0)
        p = np.column_stack([rr * np.cos(a), rr * np.sin(a)])
        i = np.arange(2, len(r) - 2)
        i = i[ok[i - 2] & ok[i - 1] & ok[i + 1] & ok[i + 2]]
        chord = p[i + 1] - p[i - 1]
        length = np.hypot(chord[:, 0], chord[:, 1])
        u = chord / np.maximum(length, 1e-12)[:, None]

        def off(q: NDArray) -> NDArray:
            d = q - p[i - 1]
            return np.abs(d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0])

        keep = ((length > 0) & (length < CHORD_MAX_M)
                & (off(p[i - 2]) < COLLINEAR_TOL_M) & (off(p[i + 2]) < COLLINEAR_TOL_M))
        i, u = i[keep], u[keep]
        cos_inc = np.abs(np.cos(a[i]) * u[:, 1] - np.sin(a[i]) * u[:, 0])
        inc = np.degrees(np.arccos(np.clip(cos_inc, 0.0, 1.0)))
        b = np.clip(np.searchsorted(edges, inc, side="right") - 1, 0, len(n) - 1)
        n += np.bincount(b, minlength=len(n))
        k += np.bincount(b, weights=(~np.isfinite(r[i])).astype(np.float64), minlength=len(n))
    with np.errstate(invalid="ignore", divide="ignore"):
        return n.astype(np.int64), np.where(n > 0, k / n, np.nan)


def noise_by_range(d2: NDArray, r: NDArray, edges_m: NDArray) -> NDArray:
    r"""Robust range-noise std per range band from second differences (:func:`second_differences`).

    :math:`\hat\sigma = 1.4826\,\mathrm{MAD}(d_2) / \sqrt{6}`: the median absolute deviation
    ignores the few second differences that straddle a small edge. NaN for an empty band.

    Args:
        d2: (D,) metres; r: (D,) metres; edges_m: (B+1,) band edges, metres.
    Returns:
        (B,) metres.
    """
    d2, r = np.asarray(d2, dtype=np.float64), np.asarray(r, dtype=np.float64)
    out = np.full(len(edges_m) - 1, np.nan)
    for k, (lo, hi) in enumerate(zip(edges_m[:-1], edges_m[1:])):
        x = d2[(r >= lo) & (r < hi)]
        if len(x):
            out[k] = 1.4826 * np.median(np.abs(x - np.median(x))) / np.sqrt(6.0)
    return out


def scan_statistics(scans: Iterable[Scan], *, jump_m: float = JUMP_M,
                    max_range_m: float = MAX_RANGE_M) -> ScanStatistics:
    """Pool the statistics of :class:`ScanStatistics` over ``scans``.

    The no-return fraction counts every ray of the fan (up to the scanner's own range limit, which
    is what a real driver reports); widths, counts, jumps, second differences and veil points use
    only returns within ``max_range_m``. Widths are of segments of >= 2 points (a single point
    has no width); scans without a clean edge add nothing to ``veil_point_frac``.
    """
    widths, counts, jumps, empty, d2s, iso, veil = [], [], [], [], [], [], []
    for scan in scans:
        n, w = scan_segments(scan.ranges, scan.angles, jump_m=jump_m, max_range_m=max_range_m)
        counts.append(n.astype(np.float64))
        widths.append(w[n >= 2])
        jumps.append(range_jumps(scan.ranges, max_range_m=max_range_m))
        empty.append(float(np.mean(~np.isfinite(scan.ranges))) if len(scan.ranges) else 0.0)
        d2s.append(second_differences(scan.ranges, jump_m=jump_m, max_range_m=max_range_m)[0])
        miss, cand = isolated_dropouts(scan.ranges, jump_m=jump_m)
        iso.append(miss / cand if cand else 0.0)
        v, c = edge_veils(scan.ranges, jump_m=jump_m, max_range_m=max_range_m)
        if v + c:
            veil.append(v / (v + c))

    def cat(xs: list[NDArray]) -> NDArray:
        return np.concatenate(xs) if xs else np.zeros(0)

    return ScanStatistics(segment_width_m=cat(widths), points_per_segment=cat(counts),
                          range_jump_m=cat(jumps), no_return_frac=np.asarray(empty, dtype=np.float64),
                          second_difference_m=cat(d2s), isolated_dropout_frac=np.asarray(iso, dtype=np.float64),
                          veil_point_frac=np.asarray(veil, dtype=np.float64))


def _sample(name: str, x: NDArray) -> NDArray:
    x = np.sort(np.asarray(x, dtype=np.float64).reshape(-1))
    if len(x) == 0:
        raise InputError(f"{name}: empty sample")
    if not np.all(np.isfinite(x)):
        raise InputError(f"{name}: sample has non-finite values")
    return x


def wasserstein1(a: NDArray, b: NDArray) -> float:
    r"""Wasserstein-1 distance between two empirical distributions, in their unit.

    :math:`W_1 = \int_0^1 |F_a^{-1}(u) - F_b^{-1}(u)|\, du` with the empirical quantile functions,
    which are step functions with steps at :math:`k/n` and :math:`l/m`; the integral is summed
    exactly over the union of those steps (no interpolation), so it equals
    :math:`\int |F_a(x) - F_b(x)|\, dx`. Shifting one sample by :math:`c` gives :math:`|c|`.
    """
    a, b = _sample("wasserstein1", a), _sample("wasserstein1", b)
    u = np.union1d(np.arange(len(a) + 1) / len(a), np.arange(len(b) + 1) / len(b))
    mid = 0.5 * (u[:-1] + u[1:])
    qa = a[np.minimum((mid * len(a)).astype(np.int64), len(a) - 1)]
    qb = b[np.minimum((mid * len(b)).astype(np.int64), len(b) - 1)]
    return float(np.sum(np.diff(u) * np.abs(qa - qb)))


def ks_statistic(a: NDArray, b: NDArray) -> float:
    r"""Two-sample Kolmogorov-Smirnov statistic :math:`\sup_x |F_a(x) - F_b(x)|` (unitless, [0, 1]).

    The empirical CDFs are right-continuous steps, so the supremum is attained at a sample value;
    both CDFs are evaluated at every value of the pooled sample.
    """
    a, b = _sample("ks_statistic", a), _sample("ks_statistic", b)
    x = np.concatenate([a, b])
    fa = np.searchsorted(a, x, side="right") / len(a)
    fb = np.searchsorted(b, x, side="right") / len(b)
    return float(np.max(np.abs(fa - fb)))


def compare(sim: ScanStatistics, real: ScanStatistics) -> dict[str, dict[str, float]]:
    """Per statistic: KS, W1, the two medians and sample sizes (``{name: {...}}``)."""
    out: dict[str, dict[str, float]] = {}
    for name in STATISTICS:
        a, b = sim.get(name), real.get(name)
        if len(a) == 0 or len(b) == 0:
            out[name] = {"ks": float("nan"), "w1": float("nan"), "median_sim": float("nan"),
                         "median_real": float("nan"), "n_sim": len(a), "n_real": len(b)}
            continue
        out[name] = {"ks": ks_statistic(a, b), "w1": wasserstein1(a, b),
                     "median_sim": float(np.median(a)), "median_real": float(np.median(b)),
                     "n_sim": len(a), "n_real": len(b)}
    return out
