"""Community territories phi_k(x): a soft k-nearest-neighbour vote under an anisotropic
Mahalanobis distance, paper §Communities (Eq. mahalanobis)."""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from socialfg.config import CommunityConfig
from socialfg.errors import ShapeError
from socialfg._jit import HAVE_NUMBA, njit
from socialfg.ties.communities import find_communities
from socialfg.types import Communities, GridSpec

logger = logging.getLogger(__name__)

_STILL = 1e-9  # m/s; below this the velocity has no direction and Sigma = beta I


def _inverse_axes(vel: NDArray, alpha: float, beta: float) -> tuple[NDArray, NDArray, NDArray]:
    """Unit velocity directions (M, 2) and the inverse eigenvalues along (M,) and across (M,) them."""
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = speed > _STILL
    u = np.where(moving[:, None], vel / np.where(moving, speed, 1.0)[:, None], np.array([1.0, 0.0]))
    return u, 1.0 / (alpha * np.where(moving, speed, 0.0) + beta), np.full(len(vel), 1.0 / beta)


def mahalanobis_sq(x: NDArray, y: NDArray, vel: NDArray, *, alpha: float, beta: float) -> NDArray:
    r"""Anisotropic distance from agent y to points x, paper Eq. mahalanobis (eq:mahalanobis).

    .. math:: d(x, y) = (x - y)^\top \Sigma^{-1} (x - y)

    where :math:`\Sigma` has its first eigenvector along the agent velocity :math:`v` with
    eigenvalue :math:`\alpha \|v\| + \beta` and the second, across it, with eigenvalue
    :math:`\beta`; so points ahead of or behind a walker are nearer than points beside it. For
    :math:`\|v\| \approx 0` it is :math:`\Sigma = \beta I`.

    Args:
        x: (..., 2) float64, metres, world frame.
        y: (2,) float64, metres, world frame: the agent.
        vel: (2,) float64, m/s, world frame: the agent's velocity.
        alpha: m·s (m² of eigenvalue per m/s of speed), >= 0; paper 0.2.
        beta: m², > 0; paper 0.1.
    Returns:
        (...) float64, dimensionless (squared Mahalanobis distance).
    Raises:
        ShapeError: ``y`` or ``vel`` is not (2,), or ``x`` does not end in 2.
    """
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    va = np.asarray(vel, dtype=np.float64)
    if xa.shape[-1:] != (2,) or ya.shape != (2,) or va.shape != (2,):
        raise ShapeError(f"mahalanobis_sq: expected x (..., 2), y (2,), vel (2,), "
                         f"found {xa.shape}, {ya.shape}, {va.shape}")
    u, inv_along, inv_across = _inverse_axes(va[None], alpha, beta)
    d = xa - ya
    along = d[..., 0] * u[0, 0] + d[..., 1] * u[0, 1]
    across = -d[..., 0] * u[0, 1] + d[..., 1] * u[0, 0]
    return along**2 * inv_along[0] + across**2 * inv_across[0]


def territory(pos: NDArray, vel: NDArray, labels: NDArray, k: int, grid: GridSpec, *,
              cfg: CommunityConfig, compiled: bool = True, cells: NDArray | None = None) -> NDArray:
    r"""Territory :math:`\phi_k(x)` of every community on a grid, paper §Communities.

    For every cell centre x, the squared Mahalanobis distance (:func:`mahalanobis_sq`) to every
    agent i with its own :math:`\Sigma_i`; the ``n = min(knn_k, M)`` nearest vote, and
    :math:`\phi_k(x)` is the fraction of them in community k.

    Choice: the paper runs "a k-nearest neighbor classifier" and calls :math:`\phi_k(x)` a
    probability; we take the soft vote (fraction of the n neighbours), not the hard majority, so
    it sums to 1 over k in every cell. Agents tied at the n-th distance share the votes left
    equally (:func:`_vote_fractions`; it went to the lower agent index, so the listing order
    changed a cell now and then). The compiled path (used when numba is present) and the numpy
    path, the reference, give bitwise the same territories.

    Args:
        pos: (M, 2) float64, metres, world frame.
        vel: (M, 2) float64, m/s, world frame.
        labels: (M,) int64 in [0, k), community of each agent.
        k: number of communities K.
        grid: the grid (H, W).
        cfg: ``alpha``, ``beta``, ``knn_k``.
        compiled: the numba kNN vote when numba is present (false: the numpy path, the reference).
        cells: (H, W) bool, the cells whose vote is wanted (the imputation reads phi only where
            q can be above 0, about 5 % of a dense frame's grid); each is the full grid's value,
            the other cells are 0. None = every cell.
    Returns:
        (K, H, W) float64 in [0, 1], summing to 1 over K in every cell of ``cells`` ((0, H, W)
        when M = 0).
    Raises:
        ShapeError: shapes differ, or labels outside [0, k).
    """
    p = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    lab = np.asarray(labels, dtype=np.int64)
    m = len(p)
    h, w = grid.shape
    if v.shape != (m, 2) or lab.shape != (m,):
        raise ShapeError(f"territory: expected pos (M, 2), vel (M, 2), labels (M,), "
                         f"found {p.shape}, {v.shape}, {lab.shape}")
    if m and (lab.min() < 0 or lab.max() >= k):
        raise ShapeError(f"territory: labels must lie in [0, {k}), found [{lab.min()}, {lab.max()}]")
    if m == 0:
        if k != 0:
            raise ShapeError(f"territory: {k} communities but no agents")
        return np.zeros((0, h, w))
    if cells is not None:
        cells = np.asarray(cells, dtype=bool)
        if cells.shape != (h, w):
            raise ShapeError(f"territory: cells mask {cells.shape} != grid {(h, w)}")

    # The scaled components are separable in x and y, so only two (cells, M) adds and one sum of
    # squares touch the wanted cells; float32 is ample for ranking neighbours.
    u, inv_along, inv_across = _inverse_axes(v, cfg.alpha, cfg.beta)
    sa, sc = np.sqrt(inv_along), np.sqrt(inv_across)
    xs = grid.xs()[:, None] - p[:, 0]  # (W, M)
    ys = grid.ys()[:, None] - p[:, 1]  # (H, M)
    ay = (ys * (u[:, 1] * sa)).astype(np.float32)
    ax = (xs * (u[:, 0] * sa)).astype(np.float32)
    cy = (ys * (u[:, 0] * sc)).astype(np.float32)
    cx = (xs * (u[:, 1] * sc)).astype(np.float32)
    n = min(cfg.knn_k, m)
    want = np.ones((h, w), dtype=bool) if cells is None else cells
    if compiled and HAVE_NUMBA and n < m:  # compiled kNN vote, the same float32 distances (issue 12)
        return np.ascontiguousarray(_knn_counts(ay, ax, cy, cx, lab, k, n, want).transpose(2, 0, 1))
    rows, cols = np.nonzero(want)
    along = ay[rows] + ax[cols]  # (cells, M): the same float32 sums as the full (H, W, M) grid
    across = cy[rows] - cx[cols]
    np.square(along, out=along)
    np.square(across, out=across)
    along += across
    dist = along
    if n < m:
        nth = np.partition(dist, n - 1, axis=1)[:, n - 1:n]
        below, tied = dist < nth, dist == nth
    else:
        below, tied = np.ones_like(dist, dtype=bool), np.zeros_like(dist, dtype=bool)
    nc = len(rows)
    cell = k * np.arange(nc)[:, None]
    n_below = np.bincount((lab + cell)[below], minlength=k * nc).reshape(nc, k)
    n_tied = np.bincount((lab + cell)[tied], minlength=k * nc).reshape(nc, k)
    phi = np.zeros((k, h, w))
    phi[:, rows, cols] = _vote_fractions(n_below.astype(np.float64), n_tied.astype(np.float64), n).T
    return phi


def _vote_fractions(n_below: NDArray, n_tied: NDArray, n: int) -> NDArray:
    """phi_k = (agents of k below the n-th distance + those of k at it x the share each) / n, per
    cell, rows of (cells, K) counts; the share is the votes left, ``n - below``, over the tied.

    Choice: a tie at the n-th distance is shared, so the vote is a function of the distances and
    labels alone (invariant to the listing order). :func:`_knn_counts` does the same float64
    operations per cell (the counts are small integers, so their sums are exact in any order)."""
    below = n_below.sum(axis=1, keepdims=True)
    tied = n_tied.sum(axis=1, keepdims=True)
    share = np.divide(n - below, tied, out=np.zeros_like(tied), where=tied > 0)
    return (n_below + n_tied * share) / n


@njit(cache=True, nogil=True)
def _knn_counts(ay, ax, cy, cx, lab, k, n, want):  # pragma: no cover - compiled
    """(H, W, K) territories from the ``n`` nearest agents per cell of ``want`` (0 elsewhere), the
    float32 distances of the numpy path: a first pass finds the n-th distance, a second counts the
    agents below and at it (then :func:`_vote_fractions`' arithmetic)."""
    h, m = ay.shape
    w = ax.shape[0]
    out = np.zeros((h, w, k))
    best_d = np.empty(n, np.float32)
    n_below = np.zeros((1, k))
    n_tied = np.zeros((1, k))
    for i in range(h):
        for j in range(w):
            if not want[i, j]:
                continue
            filled = 0
            for a in range(m):
                al = ay[i, a] + ax[j, a]
                ac = cy[i, a] - cx[j, a]
                d = al * al + ac * ac
                if filled < n:
                    pos = filled
                    filled += 1
                elif d < best_d[n - 1]:
                    pos = n - 1
                else:
                    continue
                while pos > 0 and best_d[pos - 1] > d:
                    best_d[pos] = best_d[pos - 1]
                    pos -= 1
                best_d[pos] = d
            nth = best_d[n - 1]
            n_below[:] = 0.0
            n_tied[:] = 0.0
            for a in range(m):
                al = ay[i, a] + ax[j, a]
                ac = cy[i, a] - cx[j, a]
                d = al * al + ac * ac
                if d < nth:
                    n_below[0, lab[a]] += 1.0
                elif d == nth:
                    n_tied[0, lab[a]] += 1.0
            below = 0.0
            tied = 0.0
            for c in range(k):
                below += n_below[0, c]
                tied += n_tied[0, c]
            share = (n - below) / tied if tied > 0 else 0.0
            for c in range(k):
                out[i, j, c] = (n_below[0, c] + n_tied[0, c] * share) / n
    return out


def community_of(phi: NDArray) -> NDArray:
    """The most likely community of every cell (argmax over k of phi_k).

    Args:
        phi: (K, H, W) float64, territories.
    Returns:
        (H, W) int64 in [0, K); -1 everywhere when K = 0 (no community, not a failure).
    Raises:
        ShapeError: ``phi`` is not 3-D.
    """
    f = np.asarray(phi, dtype=np.float64)
    if f.ndim != 3:
        raise ShapeError(f"community_of: expected phi (K, H, W), found {f.shape}")
    if f.shape[0] == 0:
        return np.full(f.shape[1:], -1, dtype=np.int64)
    return f.argmax(axis=0).astype(np.int64)


def build_communities(pos: NDArray, vel: NDArray, strong: NDArray, grid: GridSpec, *,
                      cfg: CommunityConfig, cells: NDArray | None = None) -> Communities:
    """Communities of the detections and their territories on ``grid``, paper §Communities.

    Args:
        pos: (M, 2) float64, metres, world frame.
        vel: (M, 2) float64, m/s, world frame.
        strong: (M, M) bool, strong ties among them.
        grid: the grid of the territories.
        cfg: the territory parameters.
        cells: (H, W) bool, the cells whose territories are needed (:func:`territory`; None = all).
    Returns:
        :class:`~socialfg.types.Communities` with labels, velocities and territories.
    """
    labels, velocity = find_communities(strong, vel)
    phi = territory(pos, vel, labels, len(velocity), grid, cfg=cfg, cells=cells)
    return Communities(labels=labels, velocity=velocity, territory=phi, grid=grid)
