"""Temporal train/test split of a trajectory table (paper: 70:30)."""
from __future__ import annotations

from socialfg.errors import InputError
from socialfg.types import Trajectories


def split_frame(traj: Trajectories, train_fraction: float = 0.7) -> float:
    """The frame at which :func:`temporal_split` cuts: ``min + fraction * (max - min)``."""
    if not (0.0 < train_fraction < 1.0):
        raise InputError(f"temporal_split: expected 0 < train_fraction < 1, found {train_fraction}")
    if len(traj) == 0:
        raise InputError(f"temporal_split: empty trajectory table ({traj.source})")
    f0, f1 = int(traj.frame[0]), int(traj.frame[-1])  # rows are sorted by frame
    return f0 + train_fraction * (f1 - f0)


def temporal_split(traj: Trajectories, train_fraction: float = 0.7) -> tuple[Trajectories, Trajectories]:
    """Split the frame *range* (not the rows) at ``train_fraction``.

    Choice: the paper says "70:30 temporal split"; we cut the span ``[min frame, max frame]`` so
    that both parts cover contiguous time, train = frames < cut, test = frames >= cut. A track
    crossing the cut is split in two (same agent id in both parts).

    Args:
        traj: the table.
        train_fraction: in (0, 1).
    Returns:
        (train, test) tables.
    Raises:
        InputError: fraction outside (0, 1) or an empty table.
    """
    cut = split_frame(traj, train_fraction)
    is_train = traj.frame < cut
    return traj.select(is_train), traj.select(~is_train)


def eligible_agents(traj: Trajectories, *, min_duration_s: float):
    """(R,) int64 ids of the people observed for at least ``min_duration_s`` seconds in ``traj``
    (the candidates for a simulated robot: training, calibration, evaluation)."""
    import numpy as np

    ids = np.unique(traj.agent_id)
    dur = np.array([np.ptp(traj.t[traj.agent_id == i]) for i in ids]) if len(ids) else np.zeros(0)
    return ids[dur >= min_duration_s]
