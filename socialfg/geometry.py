"""Small geometric helpers shared by the stages (angles, rotations, headings)."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def wrap_angle(a: NDArray) -> NDArray:
    """Wrap radians to (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def to_local(points: NDArray, origin: NDArray, heading: NDArray) -> NDArray:
    r"""Express world points in the frame at ``origin`` with ``heading``: :math:`R^\top (p - o)`.

    Args:
        points: (..., 2) metres, world frame.
        origin: (..., 2) metres, world frame (broadcast against ``points``).
        heading: (...,) radians, world frame.
    Returns:
        (..., 2) metres in the local frame (x forward, y left).
    """
    d = np.asarray(points, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def heading_from_velocity(vel: NDArray, agent_id: NDArray, *, still_speed_mps: float,
                          no_heading: float = np.nan) -> NDArray:
    """Heading of each row from its velocity, held from the agent's last moving row when still.

    Rows must be grouped in time order per agent (any interleaving of agents is fine as long as each
    agent's rows appear in time order). Before an agent first moves, its first moving heading is used.

    Choice: an agent that never moves has *no heading*: ``no_heading``, NaN by default, which the
    tie stages read as "direction-free" (docs/choices.md). Any fixed angle would be an axis of the
    world frame, so tie classes and tie maps would turn with the world, not with the scene. The
    sensing stages, which need some orientation for a body, pass 0.

    Args:
        vel: (N, 2) m/s, world frame.
        agent_id: (N,) int64.
        still_speed_mps: below this speed the heading is held.
        no_heading: the value given to the rows of an agent that never moves.
    Returns:
        (N,) radians, world frame (``no_heading`` for agents that never move).
    """
    vel = np.asarray(vel, dtype=np.float64)
    aid = np.asarray(agent_id)
    n = len(aid)
    out = np.zeros(n)
    if n == 0:
        return out
    order = np.lexsort((np.arange(n), aid))  # stable grouping by agent, time order kept
    v = vel[order]
    a = aid[order]
    raw = np.arctan2(v[:, 1], v[:, 0])
    moving = np.hypot(v[:, 0], v[:, 1]) >= still_speed_mps
    idx = np.arange(n)
    start = np.r_[True, a[1:] != a[:-1]]
    group_start = np.maximum.accumulate(np.where(start, idx, 0))
    # Forward fill: last moving index within the group.
    last = np.where(moving, idx, -1)
    last = np.maximum.accumulate(last)
    valid = last >= group_start
    # Backward fill for the leading still rows: next moving index within the group.
    nxt = np.where(moving, idx, n)
    nxt = np.minimum.accumulate(nxt[::-1])[::-1]
    group_end = np.minimum.accumulate(np.where(np.r_[a[1:] != a[:-1], True], idx, n)[::-1])[::-1]
    has_next = nxt <= group_end
    src = np.where(valid, last, np.where(has_next, nxt, -1))
    h = np.where(src >= 0, raw[np.clip(src, 0, n - 1)], no_heading)
    out[order] = h
    return out
