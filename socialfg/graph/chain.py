r"""A direct solver for the tracker's window: one block chain per track, coupled at the last slot.

The damped normal equations :math:`(H + \lambda I)\delta = -g` of the window graph
(:func:`socialfg.graph.tracker.window_problem`) have a known shape: per track, its (x, v) states
of consecutive slots form a block-tridiagonal chain (4x4 blocks: detections and the joint prior
on the diagonal, WNOA motion between slots), and the tie factors couple a few tracks' *last*
slots. Eliminating every chain from its first slot onto its last (a Kalman-style forward pass,
4x4 Cholesky factors), solving the small dense system of the coupled last slots, and
back-substituting is exact, linear in the window's size, and needs no general sparse
factorisation (SuperLU was 40 % of the tracker's time, issue 12). Compiled with numba; the
sparse LU (:class:`socialfg.graph.batched.NormalEquations`) is the fallback and the reference a
test holds it to.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from socialfg._jit import HAVE_NUMBA, njit


@njit(cache=True, nogil=True)
def _chol4(a):  # pragma: no cover - compiled
    """Lower Cholesky factor of a 4x4 SPD matrix (raises on a non-positive pivot)."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not s > 0.0:
            raise ValueError("chain solver: matrix not positive definite")
        low[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= low[i, k] * low[j, k]
            low[i, j] = t / low[j, j]
    return low


@njit(cache=True, nogil=True)
def _chol_solve(low, b):  # pragma: no cover - compiled
    """Solve L L^T X = B for (n, m) B."""
    n, m = b.shape
    x = b.copy()
    for c in range(m):
        for i in range(n):
            s = x[i, c]
            for k in range(i):
                s -= low[i, k] * x[k, c]
            x[i, c] = s / low[i, i]
        for i in range(n - 1, -1, -1):
            s = x[i, c]
            for k in range(i + 1, n):
                s -= low[k, i] * x[k, c]
            x[i, c] = s / low[i, i]
    return x


@njit(cache=True, nogil=True)
def chain_solve(rows, cols, vals, g, lam, track, level, local, n_tracks, n_levels, coupled):  # pragma: no cover
    """:math:`\\delta = -(H + \\lambda I)^{-1} g` for H given as COO triplets (duplicates summed).

    Args:
        track, level, local: (2n,) each unknown's track, slot and place in its 4-vector state.
        coupled: (n_tracks,) position of a track in the last-slot coupled system, or -1.
    """
    nu = g.shape[0]
    d = np.zeros((n_tracks, n_levels, 4, 4))
    o = np.zeros((n_tracks, n_levels, 4, 4))  # o[t, l]: rows level l, columns level l + 1
    y = np.zeros((n_tracks, n_levels, 4))
    present = np.zeros((n_tracks, n_levels), np.bool_)
    n_c = 0
    for t in range(n_tracks):
        if coupled[t] >= 0:
            n_c += 1
    cmat = np.zeros((4 * n_c, 4 * n_c))
    for u in range(nu):
        present[track[u], level[u]] = True
        y[track[u], level[u], local[u]] = -g[u]
    for p in range(vals.shape[0]):
        r, c, v = rows[p], cols[p], vals[p]
        tc, lc, kc = track[c], level[c], local[c]
        tr, lr, kr = track[r], level[r], local[r]
        if tr == tc:
            if lr == lc:
                d[tr, lr, kr, kc] += v
            elif lc == lr + 1:
                o[tr, lr, kr, kc] += v
            elif lr != lc + 1:
                raise ValueError("chain solver: a coupling between non-consecutive slots")
        else:
            if coupled[tr] < 0 or coupled[tc] < 0 or lr != n_levels - 1 or lc != n_levels - 1:
                raise ValueError("chain solver: tracks coupled away from the last slot")
            cmat[4 * coupled[tr] + kr, 4 * coupled[tc] + kc] += v
    for t in range(n_tracks):
        for lv in range(n_levels):
            for i in range(4):
                d[t, lv, i, i] += lam if present[t, lv] else 1.0
    # forward: eliminate each chain onto its last slot
    lows = np.zeros((n_tracks, n_levels, 4, 4))
    xo = np.zeros((n_tracks, n_levels, 4, 5))
    rhs = np.zeros((4, 5))
    for t in range(n_tracks):
        s = d[t, 0].copy()
        yy = y[t, 0].copy()
        for lv in range(n_levels - 1):
            low = _chol4(s)
            lows[t, lv] = low
            for i in range(4):
                for j in range(4):
                    rhs[i, j] = o[t, lv, i, j]
                rhs[i, 4] = yy[i]
            x = _chol_solve(low, rhs)
            xo[t, lv] = x
            s = d[t, lv + 1].copy()
            yy = y[t, lv + 1].copy()
            for i in range(4):
                for j in range(4):
                    acc = 0.0
                    for k in range(4):
                        acc += o[t, lv, k, i] * x[k, j]
                    s[i, j] -= acc
                acc = 0.0
                for k in range(4):
                    acc += o[t, lv, k, i] * x[k, 4]
                yy[i] -= acc
        d[t, n_levels - 1] = s
        y[t, n_levels - 1] = yy
    # the last slots: independent 4x4 systems, and one dense system for the coupled tracks
    delta = np.zeros((n_tracks, n_levels, 4))
    if n_c > 0:
        a = cmat.copy()
        b = np.zeros((4 * n_c, 1))
        for t in range(n_tracks):
            ct = coupled[t]
            if ct >= 0:
                for i in range(4):
                    b[4 * ct + i, 0] = y[t, n_levels - 1, i]
                    for j in range(4):
                        a[4 * ct + i, 4 * ct + j] += d[t, n_levels - 1, i, j]
        lc_ = np.linalg.cholesky(a)
        xc = _chol_solve(lc_, b)
        for t in range(n_tracks):
            ct = coupled[t]
            if ct >= 0:
                for i in range(4):
                    delta[t, n_levels - 1, i] = xc[4 * ct + i, 0]
    one = np.zeros((4, 1))
    for t in range(n_tracks):
        if coupled[t] < 0:
            low = _chol4(d[t, n_levels - 1])
            for i in range(4):
                one[i, 0] = y[t, n_levels - 1, i]
            x1 = _chol_solve(low, one)
            for i in range(4):
                delta[t, n_levels - 1, i] = x1[i, 0]
        # back substitution: delta_l = S_l^-1 y_l - (S_l^-1 O_l) delta_{l+1}
        for lv in range(n_levels - 2, -1, -1):
            for i in range(4):
                acc = xo[t, lv, i, 4]
                for j in range(4):
                    acc -= xo[t, lv, i, j] * delta[t, lv + 1, j]
                delta[t, lv, i] = acc
    out = np.empty(nu)
    for u in range(nu):
        out[u] = delta[track[u], level[u], local[u]]
    return out


class ChainLayout:
    """Which track, slot and state entry each unknown of a window problem is (built once per
    problem), and which tracks the ties couple.

    Args:
        track_of_row, slot_of_row: (n_rows,) the window's rows (x variables are rows, then v).
        tie_tracks: tracks (indices into the unique track list) that a tie factor touches.
    """

    def __init__(self, track_of_row: NDArray, slot_of_row: NDArray, n_slots: int, tied_rows: NDArray) -> None:
        n = len(track_of_row)
        _, tr = np.unique(track_of_row, return_inverse=True)
        self.n_tracks = int(tr.max()) + 1 if n else 0
        self.n_levels = int(n_slots)
        # unknowns: x rows (2r, 2r+1), then v rows (2n + 2r, 2n + 2r + 1)
        self.track = np.concatenate([np.repeat(tr, 2), np.repeat(tr, 2)]).astype(np.int64)
        self.level = np.concatenate([np.repeat(slot_of_row, 2), np.repeat(slot_of_row, 2)]).astype(np.int64)
        self.local = np.concatenate([np.tile([0, 1], n), np.tile([2, 3], n)]).astype(np.int64)
        coupled = np.full(self.n_tracks, -1, dtype=np.int64)
        tied = np.unique(tr[np.asarray(tied_rows, dtype=np.int64)]) if len(tied_rows) else np.zeros(0, np.int64)
        coupled[tied] = np.arange(len(tied))
        self.coupled = coupled

    def solve(self, rows: NDArray, cols: NDArray, vals: NDArray, g: NDArray, lam: float) -> NDArray:
        """:math:`-(H + \\lambda I)^{-1} g` for the window's H as COO triplets (int64 rows and columns)."""
        return chain_solve(rows, cols, vals, g, float(lam), self.track, self.level, self.local, self.n_tracks,
                           self.n_levels, self.coupled)


__all__ = ["ChainLayout", "HAVE_NUMBA", "chain_solve"]
