r"""Offline smoother, between stages 2 and 3: from a re-linked chain of tracklets to a span to smooth.

A span covers every step from a track's first to its last state: its detections, the undetected
steps between them (BRIDGED), and a short extrapolation before the first and after the last
detection (COASTING), which moves with the crowd (:class:`~socialfg.pipeline.relink.CrowdFlow`)
and stops where the scans show the person is not: deeper than ``free_tol_m`` in space the LiDAR
saw free, beyond the sensor range, or within ``exclusion_m`` of a detection (somebody detected
stands there). Every undetected state gets the crowd flow there as a velocity prior.

:class:`Visibility` holds the per-scan views of the blind-spot grids, built lazily and cached:
seen-free lookups, the depth inside seen-free space (a distance transform) and the occlusion
factor's surface.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from socialfg.factors import OcclusionSurface
from socialfg.pipeline.relink import CrowdFlow
from socialfg.pipeline.smoother_graph import Span
from socialfg.pipeline.smoother_tracklets import Tracklet
from socialfg.types import BlindSpotGrid

FLOW_MIN_WEIGHT = 0.5  # kernel-weighted neighbours needed for a flow velocity prior


class Visibility:
    """Per-scan views of the blind-spot grids (module docstring).

    Args:
        blinds: one grid per step (None: nothing known at that step, nothing is seen free).
        range_m: the sensor range around the grid's centre (the robot), metres.
    """

    def __init__(self, blinds: Sequence[BlindSpotGrid | None], range_m: float = np.inf) -> None:
        self.blinds = list(blinds)
        self.range_m = range_m
        self._depth: dict[int, NDArray] = {}
        self._surface: dict[int, OcclusionSurface] = {}

    def in_range(self, k: int, p: NDArray) -> bool:
        """Whether point ``p`` (2,) lies on scan ``k``'s grid and within the sensor range of its centre."""
        b = self.blinds[k]
        if b is None:
            return True
        centre = b.grid.origin + np.asarray(b.grid.shape[::-1]) / (2.0 * b.grid.cells_per_m)
        return bool(b.grid.to_index(p)[2][0]) and float(np.linalg.norm(p - centre)) <= self.range_m

    def seen_free(self, k: int, pos: NDArray) -> NDArray:
        """(n,) bool: scan ``k`` saw each of ``pos`` (n, 2) free (False off its grid)."""
        b = self.blinds[k]
        if b is None:
            return np.zeros(len(pos), bool)
        iy, ix, ok = b.grid.to_index(pos)
        out = np.zeros(len(pos), bool)
        out[ok] = b.seen_free[iy[ok], ix[ok]]
        return out

    def depth(self, k: int, pos: NDArray) -> NDArray:
        """(n,) metres: how deep each of ``pos`` (n, 2) lies in the space scan ``k`` saw free
        (distance to the nearest cell not seen free, less half a cell; 0 off the grid)."""
        b = self.blinds[k]
        if b is None:
            return np.zeros(len(pos))
        d = self._depth.get(k)
        if d is None:
            d = self._depth[k] = np.maximum(distance_transform_edt(b.seen_free) - 0.5, 0.0) / b.grid.cells_per_m
        iy, ix, ok = b.grid.to_index(pos)
        out = np.zeros(len(pos))
        out[ok] = d[iy[ok], ix[ok]]
        return out

    def surface(self, k: int) -> OcclusionSurface | None:
        """The occlusion factor's surface of scan ``k`` (None without a grid)."""
        b = self.blinds[k]
        if b is None:
            return None
        s = self._surface.get(k)
        if s is None:
            s = self._surface[k] = OcclusionSurface(b)
        return s


def flow_velocity(flow: CrowdFlow, own_weight: float) -> Callable[[int, NDArray, NDArray], NDArray]:
    """The velocity a coasting tracklet takes on in the forward pass (stage 1's ``flow``): its own
    blended with the flow, :math:`(\\omega v + W u) / (\\omega + W)`, as :meth:`CrowdFlow.bridge`."""
    def velocity(k: int, p: NDArray, v: NDArray) -> NDArray:
        out = v.copy()
        for i in range(len(p)):
            u, w = flow.at(k, p[i], (), v[i])
            out[i] = (own_weight * v[i] + w * u) / (own_weight + w)
        return out
    return velocity


def coast(state: NDArray, k0: int, direction: int, times: NDArray, view: Visibility, flow: CrowdFlow | None,
          dets: Sequence[NDArray], *, limit_s: float, tol_m: float, own_weight: float, exclusion_m: float,
          exclude: tuple[int, ...]) -> NDArray:
    """Extrapolation from ``state`` (4,) at step ``k0``, one step at a time in ``direction`` (+1 or
    -1), with the crowd flow (constant velocity without one), while the rules of the module
    docstring allow it.

    Returns:
        (n, 2) float64 positions at steps ``k0 + direction * (1 .. n)``, metres.
    """
    out = []
    p, v0 = state[:2].copy(), state[2:]
    k = k0 + direction
    while 0 <= k < len(times) and abs(times[k] - times[k0]) <= limit_s + 1e-9:
        v = v0
        if flow is not None:
            u, w = flow.at(k - direction, p, exclude, v0)
            v = (own_weight * v0 + w * u) / (own_weight + w)
        p = p + v * (times[k] - times[k - direction])
        if not view.in_range(k, p) or view.depth(k, p[None])[0] > tol_m:
            break
        if len(dets[k]) and float(np.min(np.sum((dets[k] - p) ** 2, axis=1))) < exclusion_m**2:
            break
        out.append(p.copy())
        k += direction
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def chain_span(chain: Sequence[int], tracklets: Sequence[Tracklet], times: NDArray, view: Visibility,
               flow: CrowdFlow | None, dets: Sequence[NDArray], *, coast_s: float, precoast_s: float, tol_m: float,
               own_weight: float, exclusion_m: float, flow_prior: bool) -> Span:
    """A chain's span (module docstring): detections, COASTING steps before and after, initial
    values (detections interpolated, coasting extrapolated, velocities by finite differences) and
    the flow velocity prior of the undetected states."""
    trs = [tracklets[i] for i in chain]
    steps = np.concatenate([tr.steps for tr in trs])
    z = np.concatenate([tr.z for tr in trs])
    order = np.argsort(steps, kind="stable")
    steps, z = steps[order], z[order]
    first, last = int(steps[0]), int(steps[-1])
    own = tuple(int(i) for i in chain)
    head = coast(trs[0].start, first, -1, times, view, flow, dets, limit_s=precoast_s, tol_m=tol_m,
                 own_weight=own_weight, exclusion_m=exclusion_m, exclude=own)
    tail = coast(trs[-1].end, last, +1, times, view, flow, dets, limit_s=coast_s, tol_m=tol_m,
                 own_weight=own_weight, exclusion_m=exclusion_m, exclude=own)
    lo = first - len(head)
    n = last + len(tail) - lo + 1
    zz = np.full((n, 2), np.nan)
    zz[steps - lo] = z
    ts = times[lo:lo + n]
    init = np.zeros((n, 4))
    core = slice(first - lo, last - lo + 1)
    for ax in range(2):
        init[core, ax] = np.interp(ts[core], times[steps], z[:, ax])
    init[:first - lo, :2] = head[::-1]
    init[last - lo + 1:, :2] = tail
    init[:, 2:] = np.gradient(init[:, :2], ts, axis=0) if n > 1 else 0.0
    vprior = np.full((n, 2), np.nan)
    if flow is not None and flow_prior:
        for k in np.flatnonzero(~np.isfinite(zz[:, 0])).tolist():
            u, w = flow.at(lo + k, init[k, :2], own, init[k, 2:])
            if w >= FLOW_MIN_WEIGHT:
                vprior[k] = u
    return Span(lo, zz, init, vprior)
