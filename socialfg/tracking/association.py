"""Track-to-detection assignment: gated global nearest neighbour (Hungarian algorithm)."""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from socialfg.errors import ConfigError, ShapeError
from socialfg.tracking.kalman import mahalanobis_sq

logger = logging.getLogger(__name__)

_EMPTY_PAIRS = np.zeros((0, 2), dtype=np.int64)


def cost_matrix(pred_pos: NDArray, S: NDArray, det_pos: NDArray, *, gate: str,
                gate_chi2: float, gate_distance_m: float) -> tuple[NDArray, NDArray]:
    """Assignment cost of every (track, detection) pair and whether the gate admits it.

    Args:
        pred_pos: (K, 2) float64, metres, world frame, predicted track positions.
        S: (K, 2, 2) float64, m², innovation covariances (only used by the Mahalanobis gate).
        det_pos: (M, 2) float64, metres, world frame.
        gate: ``"mahalanobis"`` (cost = squared Mahalanobis distance, admitted when
            ``<= gate_chi2``) or ``"distance"`` (cost = Euclidean distance in metres, admitted when
            ``<= gate_distance_m``).
        gate_chi2: chi-square threshold (2 dof; 9.21 = 99 %).
        gate_distance_m: metres.
    Returns:
        ``(cost (K, M) float64, admitted (K, M) bool)``.
    """
    if gate == "mahalanobis":
        cost = mahalanobis_sq(pred_pos, S, det_pos)
        return cost, cost <= gate_chi2
    if gate == "distance":
        cost = np.linalg.norm(det_pos[None, :, :] - pred_pos[:, None, :], axis=-1)
        return cost, cost <= gate_distance_m
    raise ConfigError(f"tracking.gate: expected 'mahalanobis' or 'distance', found {gate!r}")


def associate(pred_pos: NDArray, S: NDArray, det_pos: NDArray, *, gate: str, gate_chi2: float,
              gate_distance_m: float) -> tuple[NDArray, NDArray, NDArray]:
    r"""One-to-one assignment of detections to tracks minimising the summed cost inside the gate.

    Choice: pairs outside the gate are forbidden by giving them a cost larger than the sum of all
    admitted costs, so the Hungarian solver (``scipy.optimize.linear_sum_assignment``) first
    maximises the number of admitted pairs, then minimises their summed cost; forbidden pairs it
    still returns are dropped. Rows and columns with no admitted pair are left out of the solve.
    The Mahalanobis cost is :math:`d^2` alone, without the :math:`\log|S|` of the full
    negative log-likelihood, so cost and gate are the same quantity.

    Args:
        pred_pos: (K, 2) float64, metres, world frame.
        S: (K, 2, 2) float64, m², innovation covariances.
        det_pos: (M, 2) float64, metres, world frame.
        gate, gate_chi2, gate_distance_m: see :func:`cost_matrix`.
    Returns:
        ``pairs`` (n, 2) int64 rows ``(track index, detection index)`` sorted by track,
        ``unmatched_tracks`` (K - n,) int64 and ``unmatched_dets`` (M - n,) int64, both sorted.
    """
    pred_pos = np.asarray(pred_pos, dtype=np.float64).reshape(-1, 2)
    det_pos = np.asarray(det_pos, dtype=np.float64).reshape(-1, 2)
    k, m = len(pred_pos), len(det_pos)
    if gate == "mahalanobis" and np.shape(S) != (k, 2, 2):
        raise ShapeError(f"associate: expected S ({k}, 2, 2), found {np.shape(S)}")
    if k == 0 or m == 0:
        if gate not in ("mahalanobis", "distance"):
            raise ConfigError(f"tracking.gate: expected 'mahalanobis' or 'distance', found {gate!r}")
        return _EMPTY_PAIRS.copy(), np.arange(k, dtype=np.int64), np.arange(m, dtype=np.int64)
    cost, ok = cost_matrix(pred_pos, S, det_pos, gate=gate, gate_chi2=gate_chi2,
                           gate_distance_m=gate_distance_m)
    rows = np.flatnonzero(ok.any(axis=1))
    cols = np.flatnonzero(ok.any(axis=0))
    if len(rows) == 0:
        pairs = _EMPTY_PAIRS.copy()
    else:
        sub_ok = ok[np.ix_(rows, cols)]
        sub = cost[np.ix_(rows, cols)]
        big = 1.0 + float(sub[sub_ok].sum())
        sub = np.where(sub_ok, sub, big)
        r, c = linear_sum_assignment(sub)
        keep = sub_ok[r, c]
        pairs = np.stack([rows[r[keep]], cols[c[keep]]], axis=1).astype(np.int64)
    t_free = np.ones(k, dtype=bool)
    d_free = np.ones(m, dtype=bool)
    t_free[pairs[:, 0]] = False
    d_free[pairs[:, 1]] = False
    return pairs, np.flatnonzero(t_free).astype(np.int64), np.flatnonzero(d_free).astype(np.int64)
