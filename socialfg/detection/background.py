r"""Static-return map: reject detections on furniture, walls and anything else that never moves.

On real recorded scans the leg detectors fire on table and chair legs (6–11 per scan in the
``leg_tracker`` bags). The rule used here: **what does not move for a long time is not a walking
person.** A world-frame grid counts, per cell, in how many scans the cell was *observed* and in how
many it held a *return*:

- a cell holding a return of the scan gets a hit and counts as observed;
- a cell the scan saw through counts as observed without a hit (free space).

A cell is *static* when observed :math:`\ge` ``min_observed`` times and
:math:`\text{hits} / \text{observed} \ge` ``static_ratio``. A walking person holds a cell for a few
scans and is seen through it otherwise, so their cells stay below the ratio; a chair leg is hit in
nearly every scan that sees its cell. A person who stands still for longer than about
``min_observed`` scans becomes static too: by the rule above they are background until they walk
(the tracker's motion confirmation, ``tracking.confirm_motion_m``, makes the same bet).

Free space (Choice, a cheap approximation of ray traversal): each cell of the scan's bounding box
is assigned the ray nearest its centre's bearing; the cell counts as seen free when its centre
lies closer to the laser than that ray's return. Compared with stepping along every ray at
``cell_m / 2`` (tens of thousands of samples per scan, most of them duplicates near the laser) it
visits each cell once and, for a laser whose pose does not change (the recorded bags), its
geometry (bearing, ray, range of every cell) is computed once and reused, so an update is a
gather, a comparison and two additions. A cell behind a return on its ray is not observed, which
keeps a surface's cells static when noise moves its returns by a few centimetres. A ray without a
return sees free space out to ``no_return_free_m`` (Choice, measured: in ``positive_4.bag`` the
rays straight ahead of the laser have no return in 76 % of the scans, the room being open there;
if they observed nothing, the cells a person crosses would be observed only while the person is
in them and would turn static). Counting a dropout as free errs on the safe side: it can only
lower a cell's ratio, and a false static cell hides a person, a missed one only lets clutter in.

Storage (Choice): a dense grid in global cell indices (``floor(x / cell_m)``, world aligned, so a
moving robot maps a post to the same cell every time) that grows to the bounding box of what was
observed, by one scan window at a time on the side that needs it. Memory is the explored bounding
box: 8 bytes per cell, 8 MB for 100 m x 100 m at 0.1 m. Kilometre-long runs would want tiles.

Causality: :meth:`StaticReturnMap.update` folds in one scan (online use: only past and present
scans are known); :meth:`StaticReturnMap.from_scans` folds in a whole recording (offline, with
hindsight). :func:`reject_background_sequence` does either for a list of scans.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from socialfg.config import BackgroundConfig
from socialfg.errors import ConfigError, ShapeError
from socialfg.types import BoolArray, Detections, FloatArray, IntArray, Scan

__all__ = ["StaticReturnMap", "reject_background", "reject_background_sequence", "static_points", "background_mask",
           "own_returns_static"]

#: Relative tolerance on the spacing of ray angles: LaserScan angles are ``angle_min + i * inc``.
_UNIFORM_RTOL = 1e-6


@dataclass(frozen=True, slots=True)
class _Fan:
    """The geometry of one laser pose over a window of cells, reused while the pose stays put.

    Attributes:
        pose: (3,) the laser pose it was computed for.
        angles: (R,) the ray angles it was computed for.
        lo: (2,) int64 global (ix, iy) of the window's lower-left cell.
        shape: (H, W) window rows (y) and columns (x).
        cell: (C,) int64 flat window index of every cell inside the fan.
        ray: (C,) int64 the ray nearest each cell centre's bearing.
        rho: (C,) float32 metres from the laser to each cell centre.
    """

    pose: FloatArray
    angles: FloatArray
    lo: IntArray
    shape: tuple[int, int]
    cell: IntArray
    ray: IntArray
    rho: FloatArray

    def covers(self, scan: Scan, lo: IntArray, hi: IntArray) -> bool:
        """Whether this geometry serves ``scan`` over the window ``[lo, hi)``."""
        top = self.lo + np.array([self.shape[1], self.shape[0]])
        return (np.array_equal(self.pose, scan.pose) and np.array_equal(self.angles, scan.angles)
                and bool(np.all(lo >= self.lo)) and bool(np.all(hi <= top)))


def _returns(scan: Scan) -> BoolArray:
    """(R,) rays with a return: finite and positive (a 0 reading is a no-return in ROS drivers)."""
    r = scan.ranges
    with np.errstate(invalid="ignore"):
        return np.isfinite(r) & (r > 0.0)


def _return_points(scan: Scan) -> tuple[BoolArray, FloatArray]:
    """(R,) rays with a return (:func:`_returns`) and their (R', 2) world-frame end points."""
    ok = _returns(scan)
    ang = scan.angles[ok] + scan.pose[2]
    r = scan.ranges[ok]
    return ok, np.stack([scan.pose[0] + r * np.cos(ang), scan.pose[1] + r * np.sin(ang)], axis=1)


def _fan(scan: Scan, lo: IntArray, hi: IntArray, cell_m: float) -> _Fan:
    """Nearest ray and range of every cell centre in the window ``[lo, hi)`` (global indices)."""
    a = scan.angles
    n = len(a)
    inc = float(a[1] - a[0]) if n > 1 else 2.0 * math.pi
    if n > 1 and not (inc > 0 and np.allclose(np.diff(a), inc, rtol=_UNIFORM_RTOL, atol=1e-12)):
        # LaserScans and the simulator space rays evenly; the index arithmetic below relies on it.
        raise ShapeError(f"scan at t={scan.t:g} s: ray angles must increase in equal steps")
    w, h = int(hi[0] - lo[0]), int(hi[1] - lo[1])
    # float32 offsets from the laser (a few metres, so ~1e-6 m and ~1e-7 rad of round-off, far
    # below a cell and a ray step) run the per-cell arithmetic several times faster than float64.
    cx = ((np.arange(lo[0], hi[0]) + 0.5) * cell_m - scan.pose[0]).astype(np.float32)
    cy = ((np.arange(lo[1], hi[1]) + 0.5) * cell_m - scan.pose[1]).astype(np.float32)
    dx, dy = np.broadcast_to(cx[None, :], (h, w)).ravel(), np.broadcast_to(cy[:, None], (h, w)).ravel()
    rho = np.sqrt(dx * dx + dy * dy)
    # Bearing in the laser frame shifted into [a0 - inc/2, a0 + 2 pi - inc/2): rounding then gives
    # the nearest ray, and a 360-degree fan wraps without a special case.
    b = np.arctan2(dy, dx) - np.float32(scan.pose[2] + a[0] - 0.5 * inc)
    b -= np.float32(2.0 * math.pi) * np.floor(b * np.float32(0.5 / math.pi))
    ray = np.rint((b - np.float32(0.5 * inc)) * np.float32(1.0 / inc)).astype(np.int64)
    inside = (ray >= 0) & (ray < n)  # float32 round-off can put a bearing a hair outside
    return _Fan(scan.pose, scan.angles, lo.copy(), (h, w), np.flatnonzero(inside), ray[inside], rho[inside])


class StaticReturnMap:
    """Per-cell hit and observation counts of a sequence of scans, world frame (module docstring).

    Args:
        cfg: ``cell_m`` (cell side, metres), ``min_observed`` and ``static_ratio`` (the static rule),
            ``no_return_free_m`` (metres of free space a ray without a return sees).
    Raises:
        ConfigError: ``cell_m`` not positive, ``static_ratio`` outside [0, 1] or a negative
            ``no_return_free_m``.
    """

    def __init__(self, cfg: BackgroundConfig) -> None:
        if not (cfg.cell_m > 0 and math.isfinite(cfg.cell_m)):
            raise ConfigError(f"background.cell_m: expected > 0, found {cfg.cell_m}")
        if not 0.0 <= cfg.static_ratio <= 1.0:
            raise ConfigError(f"background.static_ratio: expected in [0, 1], found {cfg.static_ratio}")
        if not cfg.no_return_free_m >= 0:
            raise ConfigError(f"background.no_return_free_m: expected >= 0, found {cfg.no_return_free_m}")
        self.cfg = cfg
        self.cell_m = float(cfg.cell_m)
        self._lo = np.zeros(2, dtype=np.int64)  # global (ix, iy) of array cell [0, 0]
        self._hits = np.zeros((0, 0), dtype=np.int32)  # [iy, ix] scans with a return in the cell
        self._obs = np.zeros((0, 0), dtype=np.int32)  # [iy, ix] scans that observed the cell
        self._fan: _Fan | None = None
        self.n_scans = 0

    @classmethod
    def from_scans(cls, scans: Sequence[Scan], cfg: BackgroundConfig) -> "StaticReturnMap":
        """The offline map: every scan of a recording folded in (hindsight)."""
        m = cls(cfg)
        for s in scans:
            m.update(s)
        return m

    # --- building ------------------------------------------------------------------------------

    def update(self, scan: Scan) -> None:
        """Fold one scan into the counts: its return cells get a hit, the cells it saw are observed.

        Each cell counts at most once per scan (several rays ending in one cell are one hit).
        """
        self.n_scans += 1
        ok = _returns(scan)
        free_m = self.cfg.no_return_free_m
        reach = np.where(ok, scan.ranges, free_m if free_m > 0 else -np.inf)  # how far each ray saw
        seen = ok | (free_m > 0)
        if not seen.any():
            return
        ang = scan.angles[seen] + scan.pose[2]
        r = reach[seen]
        ends = np.stack([scan.pose[0] + r * np.cos(ang), scan.pose[1] + r * np.sin(ang)], axis=1)
        end_ix = np.concatenate([self._index(ends), self._index(scan.pose[None, :2])])
        lo, hi = end_ix.min(axis=0), end_ix.max(axis=0) + 1
        fan = self._fan
        if fan is None or not fan.covers(scan, lo, hi):
            if fan is not None and np.array_equal(fan.pose, scan.pose) and np.array_equal(fan.angles, scan.angles):
                # Same pose, larger extent: widen the cached window so a still laser settles on one.
                lo = np.minimum(lo, fan.lo)
                hi = np.maximum(hi, fan.lo + np.array([fan.shape[1], fan.shape[0]]))
            fan = self._fan = _fan(scan, lo, hi, self.cell_m)
        h, w = fan.shape
        obs = np.zeros(h * w, dtype=bool)
        obs[fan.cell[fan.rho < reach[fan.ray]]] = True  # centre in front of where its nearest ray ended
        hit = np.zeros(h * w, dtype=bool)
        hit_ix = end_ix[:-1][ok[seen]]
        hit[(hit_ix[:, 1] - fan.lo[1]) * w + (hit_ix[:, 0] - fan.lo[0])] = True
        obs |= hit
        self._grow(fan.lo, fan.lo + np.array([w, h]))
        y0, x0 = int(fan.lo[1] - self._lo[1]), int(fan.lo[0] - self._lo[0])
        self._hits[y0:y0 + h, x0:x0 + w] += hit.reshape(h, w)
        self._obs[y0:y0 + h, x0:x0 + w] += obs.reshape(h, w)

    def _index(self, pts: FloatArray) -> IntArray:
        """(P, 2) int64 global (ix, iy) of world points: ``floor(p / cell_m)``."""
        return np.floor(np.asarray(pts, dtype=np.float64) / self.cell_m).astype(np.int64)

    def _grow(self, lo: IntArray, hi: IntArray) -> None:
        """Enlarge the count arrays to hold the global window ``[lo, hi)``.

        Choice: a side that must grow grows by one window more than needed, so a robot driving in
        one direction reallocates every few metres, not every scan.
        """
        h, w = self._hits.shape
        cur_lo, cur_hi = self._lo, self._lo + np.array([w, h])
        if h and np.all(lo >= cur_lo) and np.all(hi <= cur_hi):
            return
        if not h:
            new_lo, new_hi = lo.copy(), hi.copy()
        else:
            pad = hi - lo
            new_lo = np.where(lo < cur_lo, lo - pad, cur_lo)
            new_hi = np.where(hi > cur_hi, hi + pad, cur_hi)
        nw, nh = (new_hi - new_lo).tolist()
        hits, obs = np.zeros((nh, nw), dtype=np.int32), np.zeros((nh, nw), dtype=np.int32)
        if h:
            y0, x0 = int(cur_lo[1] - new_lo[1]), int(cur_lo[0] - new_lo[0])
            hits[y0:y0 + h, x0:x0 + w] = self._hits
            obs[y0:y0 + h, x0:x0 + w] = self._obs
        self._lo, self._hits, self._obs = new_lo, hits, obs

    # --- queries -------------------------------------------------------------------------------

    def counts(self, points: FloatArray) -> tuple[IntArray, IntArray]:
        """``(hits, observed)`` (P,) int64 of the cells holding world points (P, 2); 0 outside."""
        return self._counts_at(self._index(np.asarray(points, dtype=np.float64).reshape(-1, 2)))

    def _counts_at(self, ix: IntArray) -> tuple[IntArray, IntArray]:
        h, w = self._hits.shape
        c = ix - self._lo
        inside = (c[..., 0] >= 0) & (c[..., 0] < w) & (c[..., 1] >= 0) & (c[..., 1] < h)
        hits = np.zeros(ix.shape[:-1], dtype=np.int64)
        obs = np.zeros(ix.shape[:-1], dtype=np.int64)
        hits[inside] = self._hits[c[..., 1][inside], c[..., 0][inside]]
        obs[inside] = self._obs[c[..., 1][inside], c[..., 0][inside]]
        return hits, obs

    def _is_static(self, hits: IntArray, obs: IntArray) -> BoolArray:
        """The static rule; a cell never observed is never static, whatever ``min_observed``."""
        return (obs >= max(self.cfg.min_observed, 1)) & (hits >= self.cfg.static_ratio * obs)

    def static_mask_of(self, points: FloatArray) -> BoolArray:
        """(P,) whether the cell holding each world point (P, 2) is static."""
        return self._is_static(*self.counts(points))

    def near_static(self, pos: FloatArray, radius_m: float) -> BoolArray:
        """(M,) whether a static cell's centre lies within ``radius_m`` of each point, or the point's
        own cell is static (so ``radius_m = 0`` asks about the point's cell alone)."""
        p = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        k = int(math.ceil(radius_m / self.cell_m)) + 1
        off = np.stack(np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1)), axis=-1).reshape(-1, 2)
        ix = self._index(p)[:, None, :] + off[None, :, :]  # (M, O, 2) candidate cells
        d = np.linalg.norm((ix + 0.5) * self.cell_m - p[:, None, :], axis=-1)
        near = (d <= radius_m) | np.all(off == 0, axis=-1)[None, :]
        return np.any(near & self._is_static(*self._counts_at(ix)), axis=1)

    def static_cells(self) -> FloatArray:
        """(S, 2) world-frame centres of the static cells (for plots and checks)."""
        iy, ix = np.nonzero(self._is_static(self._hits, self._obs))
        return (np.stack([ix, iy], axis=1) + self._lo + 0.5) * self.cell_m


def static_points(scan: Scan, static_map: StaticReturnMap, *, radius_m: float = 0.0) -> BoolArray:
    """(R,) which rays of ``scan`` return from a static cell (within ``radius_m`` of one when > 0).

    Rays without a return are False. A detector can drop these returns before segmenting.
    """
    out = np.zeros(len(scan.ranges), dtype=bool)
    ok, pts = _return_points(scan)
    if ok.any():
        out[ok] = static_map.near_static(pts, radius_m) if radius_m > 0 else static_map.static_mask_of(pts)
    return out


def own_returns_static(scan: Scan, static_map: StaticReturnMap, pos: FloatArray,
                       support_m: float) -> tuple[FloatArray, IntArray]:
    """Per detection centre (M, 2): the share of ``scan``'s returns within ``support_m`` of it that
    hit a static cell (or within one cell of one), and how many returns that is (0: no return of its
    own, share 0).

    Choice (the support rule): a detection is judged by the returns it stands on, not by what lies
    near its centre. A chair leg's returns fall in cells hit in nearly every scan; a person passing
    beside the chair, or 0.2 m in front of a pillar, returns from cells that are seen through
    otherwise. The centre rule (a static cell within ``radius_m`` of the centre) cannot tell those
    apart: on ``positive_4.bag`` it dropped the person in 18 of 295 annotated scans as they passed
    within 0.3 m of a post in front of the scanner.
    """
    p = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    share = np.zeros(len(p))
    count = np.zeros(len(p), dtype=np.int64)
    ok, pts = _return_points(scan)
    if not (len(p) and ok.any()):
        return share, count
    # A return counts as static when a static cell lies within one cell side of it: a surface's returns
    # jitter across cell edges by range noise, and the row of cells behind the surface is the one that
    # turns static (the rows in front are seen through between hits).
    static = static_map.near_static(pts, static_map.cell_m)
    near = np.linalg.norm(pts[None, :, :] - p[:, None, :], axis=-1) <= support_m  # (M, P)
    count[:] = near.sum(axis=1)
    share[count > 0] = (near & static[None, :]).sum(axis=1)[count > 0] / count[count > 0]
    return share, count


def background_mask(detections: Detections, static_map: StaticReturnMap, cfg: BackgroundConfig,
                    scan: Scan | None = None) -> BoolArray:
    """(M,) which detections are background.

    With ``scan`` (the scan they were detected in) and ``cfg.support_m > 0``: a detection with
    returns of its own within ``support_m`` is background when at least
    ``cfg.support_static_fraction`` of them hit static cells (:func:`own_returns_static`); one with
    none, and every detection without ``scan``, by the centre rule (a static cell within
    ``cfg.radius_m`` of its centre).
    """
    centre = static_map.near_static(detections.pos, cfg.radius_m)
    if scan is None or cfg.support_m <= 0 or len(detections) == 0:
        return centre
    share, count = own_returns_static(scan, static_map, detections.pos, cfg.support_m)
    return np.where(count > 0, share >= cfg.support_static_fraction, centre)


def reject_background(detections: Detections, static_map: StaticReturnMap, cfg: BackgroundConfig,
                      scan: Scan | None = None) -> Detections:
    """The detections that are not background (:func:`background_mask`; give ``scan``, the scan they
    were detected in, for the support rule).

    Every other field of the kept detections (``t``, ``vel``, ``cov``, ``score``, ``track_id``) is
    passed through unchanged, in the original order. ``cfg.enabled`` is the caller's business.
    """
    keep = ~background_mask(detections, static_map, cfg, scan)
    d = detections
    return Detections(d.t, d.pos[keep], d.vel[keep], d.cov[keep], d.score[keep], d.track_id[keep])


def reject_background_sequence(scans: Sequence[Scan], detections: Sequence[Detections], cfg: BackgroundConfig,
                               *, map_scans: Sequence[Scan] | None = None) -> list[Detections]:
    """:func:`reject_background` over a recording, one :class:`Detections` per scan.

    ``cfg.offline``: one map from ``map_scans`` (default ``scans``: every scan, hindsight) serves
    every scan. Online: scan ``k`` is folded in first, then its detections are judged by the map of
    scans ``0..k`` (causal: the present scan is known when its detections are made).

    Raises:
        ShapeError: ``scans`` and ``detections`` of different lengths.
    """
    if len(scans) != len(detections):
        raise ShapeError(f"reject_background_sequence: {len(scans)} scans but {len(detections)} detections")
    if cfg.offline:
        m = StaticReturnMap.from_scans(scans if map_scans is None else map_scans, cfg)
        return [reject_background(d, m, cfg, s) for s, d in zip(scans, detections)]
    m = StaticReturnMap(cfg)
    out = []
    for s, d in zip(scans, detections):
        m.update(s)
        out.append(reject_background(d, m, cfg, s))
    return out
