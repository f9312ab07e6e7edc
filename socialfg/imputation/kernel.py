"""Algorithm 1's inner loop (lines 20-24) compiled with numba: one hypothesis, cell by cell.

The numpy loop of :func:`socialfg.imputation.sampling.impute` spends its time in a few dozen
array operations per virtual agent (a full pass over the ~15,000 active cells for the draw, then
the update of the agent's box); each is cheap, their Python overhead is not. This kernel does the
same arithmetic in the same order on the same prepared arrays (issue 12), so it draws the same
cells: tests/imputation/test_kernel.py holds it to the numpy loop on recorded frames.

Without numba installed the numpy loop runs (``HAVE_NUMBA``).
"""
from __future__ import annotations

import math

import numpy as np

from socialfg._jit import HAVE_NUMBA, njit  # noqa: F401  (HAVE_NUMBA re-exported)


@njit(cache=True, nogil=True)
def sample_hypothesis(u, order, rank, in_nav, ay, ax, L0, top, phi_half, phi_sum_half, base0, q0, b_half, a_half,
                      kmax, box_row, absent_boxes, diff_boxes, exclusion, claim, claim_mode, m, mx,
                      r_s2, eps_s, max_virtual, tie_evidence, tie_q, draw_min_q=0.0):  # pragma: no cover - compiled
    """One hypothesis of Alg. 1 on the active cells (arrays as prepared by ``impute``).

    Args:
        u: (max_virtual,) the hypothesis' uniform draws, in order.
        order, rank: the draw order of the active cells (``sampling.draw_order``) and its inverse.
        claim_mode: 0 no claim, 1 subtract (``claim`` is a kernel), 2 multiply (an overlap).
        m, mx: the update square's half-height and half-width in cells (``sampling._UpdateTables``:
            the tables are its cells row-major, width ``2 mx + 1``).
        draw_min_q: cells with q at or below it are not drawn (``ImputationConfig.draw_min_q``).
    Returns:
        (chosen active-cell indices (v,), their communities (v,), the hypothesis' error).
    """
    n_a = q0.shape[0]
    n_t = L0.shape[0]
    L = L0.copy()
    base = base0.copy()
    q = q0.copy()
    claimed = np.zeros(n_a)
    chosen_j = np.empty(max_virtual, np.int64)
    chosen_k = np.empty(max_virtual, np.int64)
    qn = np.empty(n_a)
    cs = np.empty(n_a)
    err = 0.0
    v = 0
    while v < max_virtual and n_a > 0:
        qmax = -np.inf
        for i in range(n_a):
            qn[i] = q[i] if in_nav[i] and (draw_min_q <= 0.0 or q[i] > draw_min_q) else 0.0
            if qn[i] > qmax:
                qmax = qn[i]
        if not qmax > eps_s:  # Alg. 1, line 20
            break
        acc = 0.0
        for i in range(n_a):
            acc += qn[order[i]]
            cs[i] = acc
        target = u[v] * cs[n_a - 1]
        j = np.searchsorted(cs, target, side="right")
        if j > n_a - 1:
            j = n_a - 1
        j = order[j]
        # the local maximum of q within r_s (rows sorted: only rows within r_s can be near);
        # a tie within tie_q goes to the lowest rank, as in sampling.local_maximum
        rs = int(math.floor(math.sqrt(r_s2)))
        lo = np.searchsorted(ay, ay[j] - rs)
        hi = np.searchsorted(ay, ay[j] + rs, side="right")
        best_q = -np.inf
        for i in range(lo, hi):
            dy = ay[i] - ay[j]
            dx = ax[i] - ax[j]
            if dy * dy + dx * dx <= r_s2 and q[i] > best_q:
                best_q = q[i]
        best = -1
        for i in range(lo, hi):
            dy = ay[i] - ay[j]
            dx = ax[i] - ax[j]
            if dy * dy + dx * dx <= r_s2 and q[i] >= best_q - tie_q and (best < 0 or rank[i] < rank[best]):
                best = i
        j = best
        iy, ix = ay[j], ax[j]
        qj = q[j]
        err -= math.log(max(qj, 1e-300))
        k = kmax[j]
        chosen_j[v] = j
        chosen_k[v] = k
        v += 1
        # Alg. 1, line 24: the agent's box, rows iy - m .. iy + m
        s0 = np.searchsorted(ay, iy - m)
        s1 = np.searchsorted(ay, iy + m, side="right")
        row = 2 * mx + 1
        r = box_row[k]
        for i in range(s0, s1):
            dx = ax[i] - ix
            if dx < -mx or dx > mx:
                continue  # outside the agent's square: every table is 0 there
            o = (ay[i] - iy + m) * row + dx + mx
            a_o = absent_boxes[r, o] if tie_evidence else 0.0
            d_o = diff_boxes[r, o] if tie_evidence else 0.0
            c_o = claim[o] if claim_mode != 0 else 0.0
            if a_o == 0.0 and d_o == 0.0 and c_o == 0.0 and not exclusion[o]:
                continue  # outside the agent's tie disk, exclusion and claim: q[i] would not change
            if tie_evidence:
                for t in range(n_t):
                    L[t, i] += a_o
                for t in range(n_t):
                    L[t, i] += (1.0 if top[t, i] == k else 0.0) * d_o
            if exclusion[o]:
                base[i] = 0.0
            if claim_mode == 1:
                claimed[i] += c_o
            elif claim_mode == 2:
                base[i] *= 1.0 - min(qj, 1.0) * c_o
            s = 0.0
            for t in range(n_t):
                p = phi_half[t, i]
                if p != 0.0:  # 0 * tanh(.) adds nothing
                    s += math.tanh(a_half * L[t, i] + b_half[i]) * p
            s += phi_sum_half[i]
            s *= base[i]
            if claim_mode == 1:
                s -= min(claimed[i], 1.0)
                if s < 0.0:
                    s = 0.0
            q[i] = s
    return chosen_j[:v].copy(), chosen_k[:v].copy(), err
