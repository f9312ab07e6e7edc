"""Tie classification (strong / absent) over a sliding window, paper §Social Ties.

A pair of agents has a *tie* when they are closer than ``r_max`` now; the tie is *strong* when,
over the last ``t_c`` seconds, (1) they stayed closer than ``r_max``, (2) their distance varied by
less than ``eps_l`` and (3) their headings differed by less than ``eps_theta``; otherwise *absent*.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from socialfg.config import TiesConfig
from socialfg.errors import InputError, ShapeError
from socialfg.geometry import heading_from_velocity
from socialfg.ties.tie import social_tie
from socialfg.types import Trajectories

logger = logging.getLogger(__name__)


class TrackRows(Protocol):
    """One time step of tracked agents: ``track_id`` (K,) int64, ``pos`` (K, 2) m, ``vel`` (K, 2) m/s
    (``Detections`` and the factor-graph tracker's window slots both are)."""

    track_id: NDArray
    pos: NDArray
    vel: NDArray


def window_arrays(rows: Sequence[TrackRows], ids: NDArray, *, still_speed_mps: float) -> tuple[NDArray, NDArray]:
    """The inputs of :func:`classify_window` for agents ``ids`` over a history of time steps.

    Args:
        rows: the time steps, oldest first (the last is now).
        ids: (M,) int64 the agents wanted (e.g. the current step's ``track_id``).
        still_speed_mps: below this speed an agent's heading is held from its last moving step.
    Returns:
        (W, M, 2) positions (NaN where an agent is absent from a step) and (W, M) headings, radians
        (NaN for an agent that does not move in the window: no heading).
    """
    ids = np.asarray(ids)
    w, m = len(rows), len(ids)
    pos_w = np.full((w, m, 2), np.nan)
    vel_w = np.zeros((w, m, 2))
    for r, row in enumerate(rows):
        tid = np.asarray(row.track_id)
        if len(tid) == 0 or m == 0:
            continue
        order = np.argsort(tid)
        loc = np.minimum(np.searchsorted(tid[order], ids), len(order) - 1)
        hit = tid[order][loc] == ids
        sel = order[loc[hit]]
        pos_w[r, hit] = np.asarray(row.pos)[sel]
        vel_w[r, hit] = np.asarray(row.vel)[sel]
    # Heading per (row, id); hold the last moving heading along time for each id.
    head = heading_from_velocity(vel_w.reshape(-1, 2), np.tile(np.arange(m), w), still_speed_mps=still_speed_mps)
    return pos_w, head.reshape(w, m)


def classify_window(pos_w: NDArray, heading_w: NDArray, *, cfg: TiesConfig) -> tuple[NDArray, NDArray]:
    r"""Ties and their class for every pair of agents over one window, paper §Social Ties.

    The window covers the last ``t_c`` seconds and ends at the current frame (its last row).
    A pair (i, j) has a tie when both are present now and :math:`\|x_j - x_i\| < r_{max}` now.
    The tie is strong when, over the rows where both are present:

    1. both are present in at least ``cfg.min_presence`` of the W rows, and closer than
       ``r_max`` in every row where both are present;
    2. :math:`\max_t d_{ij}(t) - \min_t d_{ij}(t) < \epsilon_l`;
    3. :math:`|\mathrm{wrap}(\theta_i(t) - \theta_j(t))| < \epsilon_\theta` at every such row.

    A tie that fails 1, 2 or 3 is absent.

    Choice (rule 3 for people who stand still): an agent with no heading (NaN, it never moved:
    :func:`~socialfg.geometry.heading_from_velocity`) has "a similar orientation" only to another
    agent without one. Two people standing together pass (a standing group); a stander and a walker
    fail, whatever the walker's direction, so the class does not depend on the world's axes.

    Choice: the paper asks for the rules over "the last t_c time-steps" but says nothing about
    agents missing from part of the window (tracks start, sensors drop). We require the pair in the
    current frame for any tie, and presence in ``min_presence`` (default 80 %) of the rows for a
    strong tie; rules 1-3 are checked on the rows where both are present. The heading rule is
    checked at every common row (not on a circular mean), which is the stricter, literal reading:
    an agent turning away mid-window breaks the tie.

    Args:
        pos_w: (W, M, 2) float64, metres, world frame; NaN where an agent is absent.
        heading_w: (W, M) float64, radians, world frame; NaN = no heading; ignored where the agent
            is absent.
        cfg: ``r_max_m``, ``eps_l_m``, ``eps_theta_deg``, ``min_presence``.
    Returns:
        tie: (M, M) bool, symmetric, False on the diagonal.
        strong: (M, M) bool, symmetric, False on the diagonal, implies ``tie``.
    Raises:
        ShapeError: the inputs do not have the shapes above.
    """
    pos = np.asarray(pos_w, dtype=np.float64)
    hd = np.asarray(heading_w, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 2 or hd.shape != pos.shape[:2] or pos.shape[0] == 0:
        raise ShapeError(
            f"classify_window: expected pos_w (W>0, M, 2) and heading_w (W, M), found {pos.shape}, {hd.shape}"
        )
    w, m = pos.shape[:2]
    present = np.isfinite(pos).all(axis=2)  # (W, M)

    # A tie needs both agents now, closer than r_max now.
    now = pos[-1]
    d_now = np.sqrt(((now[None, :, :] - now[:, None, :]) ** 2).sum(axis=2))
    tie = (np.nan_to_num(d_now, nan=np.inf) < cfg.r_max_m) & ~np.eye(m, dtype=bool)
    strong = np.zeros((m, m), dtype=bool)
    ii, jj = np.nonzero(np.triu(tie))
    if len(ii) == 0:
        return tie, strong

    # Rules 1-3 only on the tied pairs (P of them), over the W rows: arrays are (W, P).
    both = present[:, ii] & present[:, jj]
    need = max(math.ceil(cfg.min_presence * w - 1e-9), 1)
    diff = pos[:, jj] - pos[:, ii]
    dist = np.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)  # NaN where either is absent
    # Rule 1: presence, and closer than r_max whenever both are present (NaN compares False).
    ok = (both.sum(axis=0) >= need) & ~(dist >= cfg.r_max_m).any(axis=0)
    # Rule 2: distance range over the common rows (fmax/fmin skip NaN).
    ok &= (np.fmax.reduce(dist, axis=0) - np.fmin.reduce(dist, axis=0)) < cfg.eps_l_m
    # Rule 3: |wrap(theta_i - theta_j)| < eps_theta  <=>  cos(theta_i - theta_j) > cos(eps_theta);
    # an agent with no heading (NaN: never moved) agrees only with another one without.
    c, s = np.cos(hd), np.sin(hd)
    cos_d = c[:, ii] * c[:, jj] + s[:, ii] * s[:, jj]
    free_i, free_j = np.isnan(hd[:, ii]), np.isnan(hd[:, jj])
    same = np.where(free_i | free_j, free_i & free_j, cos_d > math.cos(math.radians(cfg.eps_theta_deg)))
    ok &= ~(both & ~same).any(axis=0)

    strong[ii[ok], jj[ok]] = True
    strong |= strong.T
    return tie, strong


def window_frames(traj: Trajectories, *, cfg: TiesConfig) -> tuple[int, int]:
    """Frame step of the table and the window length W in rows, ``round(t_c * rate) + 1``.

    Args:
        traj: the table; its step is the median positive difference between consecutive frames.
        cfg: ``t_c_s``.
    Returns:
        (step, W): frames between samples in the source numbering, and rows per window.
    """
    frames = np.unique(traj.frame)
    steps = np.diff(frames)
    step = int(np.median(steps[steps > 0])) if np.any(steps > 0) else 1
    rate_hz = traj.fps / step
    return step, int(round(cfg.t_c_s * rate_hz)) + 1


def dataset_ties(traj: Trajectories, *, cfg: TiesConfig,
                 frame_stride: int = 1) -> tuple[NDArray, NDArray, NDArray]:
    """Every tie of a trajectory table: its vector (Eq. 1) and class, paper §Social Ties.

    For every frame of the table (every ``frame_stride``-th one) and every ordered pair (i, j)
    with a tie at that frame (:func:`classify_window`), the tie vector delta(x_i, x_j) in i's frame,
    with i's heading taken from its velocity (held while still).

    Choice: when i never moves in the table it has no heading and the direction of the tie is
    undefined; such a tie is *direction-free* (``directed`` False) and its vector is given as
    ``(|x_j - x_i|, 0)``. The histograms spread it over every direction at its distance
    (:func:`~socialfg.ties.histogram.tie_model_from_samples`), so what is learned does not depend on
    how the recording's axes are laid.

    Choice: the window spans ``round(t_c * rate) + 1`` rows on the table's regular frame grid
    (step = median positive frame difference, rate = fps / step); missing frames and frames before
    the table's start count as absence, so a pair seen for less than ``min_presence`` of the window
    (e.g. just after it enters) has an absent tie. Frames off the grid are snapped to the nearest
    slot (the later row wins on a collision).

    Args:
        traj: the table (sorted by frame, agent_id).
        cfg: the tie rules, and ``still_speed_mps`` for headings.
        frame_stride: evaluate every this many frames of the table (1 = all).
    Returns:
        delta: (N, 2) float64, metres, frame of agent i (x forward, y left).
        strong: (N,) bool, True for strong ties, False for absent ones.
        directed: (N,) bool, False where agent i has no heading (``delta`` is then ``(r, 0)``).
    Raises:
        InputError: ``frame_stride`` < 1.
    """
    if frame_stride < 1:
        raise InputError(f"dataset_ties: frame_stride must be >= 1, found {frame_stride}")
    if len(traj) == 0:
        return _no_ties()
    step, w = window_frames(traj, cfg=cfg)
    heading = heading_from_velocity(traj.vel, traj.agent_id, still_speed_mps=cfg.still_speed_mps)

    # Dense (F, P) arrays on the regular frame grid, NaN = absent.
    f0 = int(traj.frame.min())
    slot = np.rint((traj.frame - f0) / step).astype(np.int64)
    agents, col = np.unique(traj.agent_id, return_inverse=True)
    n_slots = int(slot.max()) + 1
    pos = np.full((n_slots, len(agents), 2), np.nan)
    hd = np.full((n_slots, len(agents)), np.nan)
    pos[slot, col] = traj.pos
    hd[slot, col] = heading
    present = np.isfinite(pos[:, :, 0])

    eval_slots = np.unique(slot)[::frame_stride]
    deltas, strongs, directed = [], [], []
    for s in eval_slots:
        idx = np.flatnonzero(present[s])  # agents present now: only they can have a tie
        if len(idx) < 2:
            continue
        lo = max(0, s - w + 1)
        pw, hw = pos[lo:s + 1, idx], hd[lo:s + 1, idx]
        if s - lo + 1 < w:  # before the table starts: pad with absent rows
            pad = w - (s - lo + 1)
            pw = np.concatenate([np.full((pad, len(idx), 2), np.nan), pw])
            hw = np.concatenate([np.full((pad, len(idx)), np.nan), hw])
        tie, strong = classify_window(pw, hw, cfg=cfg)
        ii, jj = np.nonzero(tie)
        if len(ii) == 0:
            continue
        gi, gj = idx[ii], idx[jj]
        free = np.isnan(hd[s, gi])
        d = social_tie(pos[s, gi], np.where(free, 0.0, hd[s, gi]), pos[s, gj])
        d[free] = np.stack([np.hypot(d[free, 0], d[free, 1]), np.zeros(int(free.sum()))], axis=1)
        deltas.append(d)
        strongs.append(strong[ii, jj])
        directed.append(~free)
    if not deltas:
        return _no_ties()
    delta = np.concatenate(deltas)
    is_strong = np.concatenate(strongs)
    is_directed = np.concatenate(directed)
    logger.debug("dataset_ties: %d ties (%d strong, %d direction-free) over %d frames, window %d rows",
                 len(delta), int(is_strong.sum()), int((~is_directed).sum()), len(eval_slots), w)
    return delta, is_strong, is_directed


def _no_ties() -> tuple[NDArray, NDArray, NDArray]:
    return np.zeros((0, 2)), np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
