"""Velocities by finite differences and resampling of trajectory tables onto a regular clock."""
from __future__ import annotations

import logging

import numpy as np

from socialfg.errors import InputError, ShapeError
from socialfg.types import FloatArray, IntArray, Trajectories

logger = logging.getLogger(__name__)


def finite_difference_velocity(frame: IntArray, t: FloatArray, agent_id: IntArray, pos: FloatArray) -> FloatArray:
    r"""Per-agent velocity: second-order central differences on the actual time steps.

    Same formula as :func:`numpy.gradient` with a coordinate array: interior rows use
    :math:`v_i = a\,x_{i-1} + b\,x_i + c\,x_{i+1}` with :math:`h_s = t_i - t_{i-1}`,
    :math:`h_d = t_{i+1} - t_i`, :math:`a = -h_d / (h_s (h_s + h_d))`,
    :math:`b = (h_d - h_s) / (h_s h_d)`, :math:`c = h_s / (h_d (h_s + h_d))`; a track's first and
    last rows use one-sided first-order differences. Rows need not be sorted.

    Choice: an agent with a single row gets velocity 0 (the paper is silent; NaN is forbidden).

    Args:
        frame: (N,) int64 frame index (orders each agent's rows).
        t: (N,) float64 seconds.
        agent_id: (N,) int64.
        pos: (N, 2) float64 metres, world frame.
    Returns:
        (N, 2) float64 m/s, world frame, in the input row order.
    Raises:
        ShapeError: mismatched lengths, or an agent whose times do not strictly increase.
    """
    frame = np.asarray(frame, dtype=np.int64)
    t = np.asarray(t, dtype=np.float64)
    agent_id = np.asarray(agent_id, dtype=np.int64)
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    n = len(frame)
    if not (len(t) == len(agent_id) == len(pos) == n):
        raise ShapeError(f"finite_difference_velocity: expected equal lengths, found frame {n}, t {len(t)}, "
                         f"agent_id {len(agent_id)}, pos {len(pos)}")
    vel = np.zeros((n, 2))
    if n < 2:
        return vel
    order = np.lexsort((frame, agent_id))
    a, tt, p = agent_id[order], t[order], pos[order]
    same = a[1:] == a[:-1]  # row k and k+1 belong to one agent
    dt = np.diff(tt)
    if np.any(same & ~(dt > 0)):
        k = int(np.flatnonzero(same & ~(dt > 0))[0])
        raise ShapeError(f"finite_difference_velocity: times must strictly increase within agent {a[k]}, "
                         f"found t={tt[k]} then t={tt[k + 1]}")
    has_prev = np.r_[False, same]
    has_next = np.r_[same, False]
    v = np.zeros((n, 2))
    dp = np.diff(p, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = dp / dt[:, None]  # slope[k] between rows k and k+1
    first = has_next & ~has_prev
    last = has_prev & ~has_next
    mid = has_prev & has_next
    v[first] = slope[first[:-1]]
    v[last] = slope[last[1:]]
    i = np.flatnonzero(mid)
    if i.size:
        hs, hd = tt[i] - tt[i - 1], tt[i + 1] - tt[i]
        ca = -hd / (hs * (hs + hd))
        cb = (hd - hs) / (hs * hd)
        cc = hs / (hd * (hs + hd))
        v[i] = ca[:, None] * p[i - 1] + cb[:, None] * p[i] + cc[:, None] * p[i + 1]
    vel[order] = v
    return vel


def resample(traj: Trajectories, hz: float, *, max_gap_s: float = 1.0) -> Trajectories:
    """Linear interpolation of each agent onto the regular clock ``t = k / hz``.

    New frame numbers are ``k = round(t * hz)`` and ``fps = hz``; positions and velocities are both
    interpolated linearly (velocities keep their source, e.g. the ETH file's own values).

    Choice: a clock tick inside a gap of more than ``max_gap_s`` between an agent's consecutive
    samples (e.g. SDD rows dropped as lost) is left out rather than bridged by a straight line.

    Args:
        traj: the table to resample.
        hz: the new rate, > 0.
        max_gap_s: longest time between two samples that is bridged, seconds.
    Returns:
        A new table, sorted by (frame, agent_id).
    Raises:
        InputError: ``hz`` not > 0.
    """
    if not (np.isfinite(hz) and hz > 0):
        raise InputError(f"resample: expected hz > 0, found {hz}")
    frames, agents, ts, ps, vs = [], [], [], [], []
    order = np.lexsort((traj.frame, traj.agent_id))
    a = traj.agent_id[order]
    bounds = np.flatnonzero(np.r_[True, a[1:] != a[:-1], True])
    eps = 1e-9
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        rows = order[lo:hi]
        t = traj.t[rows]
        k = np.arange(np.ceil(t[0] * hz - eps), np.floor(t[-1] * hz + eps) + 1).astype(np.int64)
        if k.size == 0:
            continue
        tk = np.clip(k / hz, t[0], t[-1])
        if len(t) > 1:
            j = np.clip(np.searchsorted(t, tk, side="right"), 1, len(t) - 1)
            keep = (t[j] - t[j - 1]) <= max_gap_s + eps
            # ticks falling exactly on a sample are always kept
            keep |= np.isclose(tk, t[j - 1]) | np.isclose(tk, t[j])
            k, tk = k[keep], tk[keep]
        pos = np.stack([np.interp(tk, t, traj.pos[rows, d]) for d in (0, 1)], axis=1)
        vel = np.stack([np.interp(tk, t, traj.vel[rows, d]) for d in (0, 1)], axis=1)
        frames.append(k)
        agents.append(np.full(len(k), a[lo], dtype=np.int64))
        ps.append(pos)
        vs.append(vel)
    if not frames:
        empty = np.zeros(0)
        return Trajectories(empty.astype(np.int64), empty, empty.astype(np.int64), empty.reshape(0, 2),
                            empty.reshape(0, 2), float(hz), traj.source)
    frame = np.concatenate(frames)
    agent = np.concatenate(agents)
    pos = np.concatenate(ps)
    vel = np.concatenate(vs)
    o = np.lexsort((agent, frame))
    logger.debug("resampled %s to %g Hz: %d -> %d rows", traj.source, hz, len(traj), len(frame))
    return Trajectories(frame[o], frame[o] / float(hz), agent[o], pos[o], vel[o], float(hz),
                        f"{traj.source} @ {hz:g} Hz")
