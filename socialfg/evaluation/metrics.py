"""Evaluation metrics: occupancy MSE (paper §Performance Evaluation) and hidden-person scores."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from socialfg.errors import ShapeError


def occupancy_mse(pi: NDArray, pi_hat: NDArray, *, mask: NDArray | None = None) -> float:
    r"""Paper Eq. (MSE): :math:`\frac{1}{A H}\sum_h \sum_{x,y} (\pi - \hat\pi^{(h)})^2`.

    A is the number of cells of the window (or of ``mask``), so the value is a per-cell mean,
    averaged over the H hypotheses.

    Args:
        pi: (H, W) ground-truth occupancy.
        pi_hat: (Hh, H, W) or (H, W) estimated occupancy per hypothesis.
        mask: optional (H, W) bool; only these cells count (e.g. the unseen ones).
    Returns:
        The mean squared error; 0.0 when the mask is empty.
    """
    pi = np.asarray(pi, dtype=np.float64)
    ph = np.asarray(pi_hat, dtype=np.float64)
    if ph.ndim == 2:
        ph = ph[None]
    if ph.shape[1:] != pi.shape:
        raise ShapeError(f"occupancy_mse: pi_hat shape {ph.shape[1:]} != pi shape {pi.shape}")
    sq = (ph - pi[None]) ** 2
    if mask is None:
        return float(sq.mean())
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return 0.0
    return float(sq[:, m].mean())


def match_points(a: NDArray, b: NDArray, *, radius_m: float) -> tuple[NDArray, NDArray]:
    """Hungarian matching of point sets ``a`` (n,2) and ``b`` (m,2), pairs farther than ``radius_m`` dropped.

    Returns:
        (ia, ib): int64 index arrays of the matched pairs.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    big = 1e6
    cost = np.where(d <= radius_m, d, big)
    ia, ib = linear_sum_assignment(cost)
    ok = cost[ia, ib] < big
    return ia[ok].astype(np.int64), ib[ok].astype(np.int64)


def hidden_people(gt_pos: NDArray, det_pos: NDArray, *, radius_m: float) -> NDArray:
    """(P,) bool: ground-truth people not matched to any detection within ``radius_m`` (Hungarian).

    Detector-agnostic definition of "hidden": whoever the robot's detections do not account for.
    """
    gt = np.asarray(gt_pos, dtype=np.float64).reshape(-1, 2)
    hidden = np.ones(len(gt), dtype=bool)
    ia, _ = match_points(gt, det_pos, radius_m=radius_m)
    hidden[ia] = False
    return hidden


def hidden_match_counts(hidden_pos: NDArray, virtual_pos: NDArray, *, robot_pos: NDArray,
                        r_nav_m: float, radius_m: float) -> tuple[int, int, int]:
    """Counts for hidden-person recall and precision inside the r_nav disk around the robot.

    Returns:
        (n_matched, n_hidden, n_virtual): matches within ``radius_m`` (Hungarian), hidden people and
        virtual agents within ``r_nav_m`` of the robot. Recall = matched / hidden, precision =
        matched / virtual, micro-averaged over frames and hypotheses by the caller.
    """
    rp = np.asarray(robot_pos, dtype=np.float64)
    h = np.asarray(hidden_pos, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(virtual_pos, dtype=np.float64).reshape(-1, 2)
    h = h[np.linalg.norm(h - rp, axis=1) <= r_nav_m]
    v = v[np.linalg.norm(v - rp, axis=1) <= r_nav_m]
    ia, _ = match_points(h, v, radius_m=radius_m)
    return len(ia), len(h), len(v)


def local_density(robot_pos: NDArray, others: NDArray, *, radius_m: float) -> float:
    """Crowd density around the robot: people within ``radius_m`` per m^2 (robot excluded)."""
    o = np.asarray(others, dtype=np.float64).reshape(-1, 2)
    n = int(np.sum(np.linalg.norm(o - np.asarray(robot_pos, dtype=np.float64), axis=1) <= radius_m))
    return n / (np.pi * radius_m**2)
