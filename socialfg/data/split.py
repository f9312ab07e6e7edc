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


def protocol_split(traj: Trajectories, train_fraction: float = 0.7,
                   validation_fraction: float = 0.0) -> tuple[Trajectories, Trajectories, Trajectories]:
    """Train / validation / test parts of the frame range (issue 11's protocol).

    Choice: by time, the validation part is the end of the training range, so the test part is the
    paper's last 30 % whatever the validation size: train = frames before
    ``train_fraction - validation_fraction`` of the span, validation = up to ``train_fraction``,
    test = the rest. Learning (ties, calibration, gate, PCF target, detector data, HERMES walls)
    sees only the train part; tuning looks at validation; the tables at test. With
    ``validation_fraction = 0`` the validation part is empty and train/test are
    :func:`temporal_split`'s.

    Raises:
        InputError: ``validation_fraction`` outside [0, train_fraction), or what
            :func:`temporal_split` raises.
    """
    if not (0.0 <= validation_fraction < train_fraction):
        raise InputError(f"data.validation_fraction: expected 0 <= data.validation_fraction < data.train_fraction "
                         f"({train_fraction}), found {validation_fraction}")
    train_val, test = temporal_split(traj, train_fraction)
    if validation_fraction == 0.0:
        return train_val, train_val.select(train_val.frame < train_val.frame.min() - 1), test
    cut = split_frame(traj, train_fraction - validation_fraction)
    return train_val.select(train_val.frame < cut), train_val.select(train_val.frame >= cut), test


def training_part(traj: Trajectories, cfg) -> Trajectories:
    """What learning may see: the train part of :func:`protocol_split` (``cfg``: a ``DataConfig``)."""
    return protocol_split(traj, cfg.train_fraction, cfg.validation_fraction)[0]


def validation_part(traj: Trajectories, cfg) -> Trajectories:
    """The validation part of :func:`protocol_split` (empty when ``cfg.validation_fraction`` is 0):
    what the imputation gate is fitted on, held out from the calibration (``cfg``: a ``DataConfig``)."""
    return protocol_split(traj, cfg.train_fraction, cfg.validation_fraction)[1]


def evaluation_part(traj: Trajectories, cfg, split: str = "test") -> Trajectories:
    """The part robots are evaluated on: ``"test"`` or ``"validation"`` of :func:`protocol_split`."""
    _, val, test = protocol_split(traj, cfg.train_fraction, cfg.validation_fraction)
    if split == "validation":
        if len(val) == 0:
            raise InputError("evaluation.split = 'validation' needs data.validation_fraction > 0")
        return val
    return test


def eligible_agents(traj: Trajectories, *, min_duration_s: float):
    """(R,) int64 ids of the people observed for at least ``min_duration_s`` seconds in ``traj``
    (the candidates for a simulated robot: training, calibration, evaluation)."""
    import numpy as np

    ids = np.unique(traj.agent_id)
    dur = np.array([np.ptp(traj.t[traj.agent_id == i]) for i in ids]) if len(ids) else np.zeros(0)
    return ids[dur >= min_duration_s]


def nested_tuning_split(traj: Trajectories, cfg):
    """The table and data config of a *nested* tuning run: the protocol repeated inside the
    train + validation range, so that nothing of the test part is ever read (``cfg``: a
    ``DataConfig``).

    With train ``t`` and validation ``v`` (0.7 and 0.15 by default) the table is cut to the frames
    before ``t`` of the span, and inside it learning sees ``[0, t - 2v)``, the gate is fitted on
    ``[t - 2v, t - v)`` and robots are scored on ``[t - v, t)``: 0-40 / 40-55 / 55-70 % of the
    recording. Choice: the nested split exists to judge what the gate itself depends on without
    scoring the frames the shipped gate was fitted on, and without touching the test part.

    Returns:
        (cropped table, DataConfig whose fractions are of the cropped span).
    Raises:
        InputError: ``v`` is 0, or ``t - 2v <= 0``.
    """
    import dataclasses

    t, v = cfg.train_fraction, cfg.validation_fraction
    if not (v > 0.0 and t - 2.0 * v > 0.0):
        raise InputError(f"nested tuning needs 0 < 2 * data.validation_fraction < data.train_fraction, found "
                         f"data.validation_fraction = {v}, data.train_fraction = {t}")
    head, _ = temporal_split(traj, t)
    return head, dataclasses.replace(cfg, train_fraction=(t - v) / t, validation_fraction=v / t)
