"""Communities: connected components of the strong-tie graph, paper §Communities."""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from socialfg.errors import ShapeError

logger = logging.getLogger(__name__)


def community_velocity(labels: NDArray, vel: NDArray, k: int) -> NDArray:
    r"""Mean velocity of each community, paper §Communities (Eq. community velocity).

    .. math:: \bar v_k = \frac{1}{|c_k|} \sum_{i \in c_k} v_i

    Args:
        labels: (M,) int64 in [0, k).
        vel: (M, 2) float64, m/s, world frame.
        k: number of communities (each must have a member).
    Returns:
        (k, 2) float64, m/s, world frame.
    Raises:
        ShapeError: shapes differ, a label is outside [0, k) or a community is empty.
    """
    lab = np.asarray(labels, dtype=np.int64)
    v = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    if lab.shape != (len(v),):
        raise ShapeError(f"community_velocity: labels {lab.shape} and vel {v.shape} differ")
    if len(lab) and (lab.min() < 0 or lab.max() >= k):
        raise ShapeError(f"community_velocity: labels must lie in [0, {k}), found [{lab.min()}, {lab.max()}]")
    size = np.bincount(lab, minlength=k)
    if np.any(size == 0):
        raise ShapeError(f"community_velocity: communities {np.flatnonzero(size == 0).tolist()} have no member")
    sums = np.stack([np.bincount(lab, weights=v[:, 0], minlength=k),
                     np.bincount(lab, weights=v[:, 1], minlength=k)], axis=1)
    return sums / size[:, None]


def find_communities(strong: NDArray, vel: NDArray) -> tuple[NDArray, NDArray]:
    """Partition agents into communities linked directly or indirectly by strong ties, paper §Communities.

    A community can be a single person. Labels are numbered 0..K-1 in the order of each
    community's first member.

    Args:
        strong: (M, M) bool, strong ties (made symmetric: a tie either way links the pair).
        vel: (M, 2) float64, m/s, world frame.
    Returns:
        labels: (M,) int64 in [0, K).
        velocity: (K, 2) float64, m/s, world frame, mean of the members (:func:`community_velocity`).
    Raises:
        ShapeError: the inputs do not have the shapes above.
    """
    s = np.asarray(strong, dtype=bool)
    v = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    m = len(v)
    if s.shape != (m, m):
        raise ShapeError(f"find_communities: expected strong ({m}, {m}) for vel {v.shape}, found {s.shape}")
    if m == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    _, raw = connected_components(csr_matrix(s | s.T), directed=False)
    _, first, inverse = np.unique(raw, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    labels = rank[inverse].astype(np.int64)
    return labels, community_velocity(labels, v, len(first))
