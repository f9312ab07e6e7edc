r"""Offline smoother, stage 2: re-link tracklets broken by occlusion, with hindsight.

A tracklet A that ends at :math:`t_A` may continue as a tracklet B that starts at
:math:`t_B \in (t_A, t_A + g_{max}]`. Both ends are known (stage 1 gives A's state at its last
detection and B's at its first, each with its covariance), so the link is scored from both sides.
Without a crowd flow (ablation ``OfflineConfig.flow = False``), over position and velocity:

.. math::
    d = s_B - F(g)\, s_A,\qquad S = F(g) P_A F(g)^\top + Q(g) + P_B,\qquad
    c_{AB} = d^\top S^{-1} d + \log\det S + \lambda_{free}\, n_{free}

with :math:`g = t_B - t_A`, :math:`F` the constant-velocity transition and :math:`Q` the WNOA
covariance (:func:`socialfg.graph.noise.wnoa_covariance`) of spectral density ``qc``: the negative
log-likelihood (up to a constant) that B is A's continuation. With the crowd flow
(:class:`CrowdFlow`, the default), A is carried across the gap with the people walking around it
(:meth:`CrowdFlow.bridge`) and only positions are compared,
:math:`d = p_B - \hat p_A(t_B)`, :math:`S = P_A^{pp} + P_B^{pp} + q_f\, g\, I_2`: in a dense flow a
hidden person keeps their place among their neighbours better than their own last velocity says
(HERMES training robots: 0.8 IDF1 points lost without it, ``OfflineConfig.flow = False``). The visibility term counts
the scans of the gap at which the cubic Hermite curve between A's end state and B's start state
(the WNOA posterior mean given both ends) lies more than ``free_tol_m`` deep inside space that
scan saw free: a person there would have been detected.

Links are chosen jointly by one assignment (Hungarian, ``scipy.optimize.linear_sum_assignment``)
of tracklet ends to tracklet starts, each used at most once, keeping only links cheaper than
``cost_max`` (that is, maximising the summed savings :math:`c_{max} - c_{AB}`); since every link
goes forward in time the result is a set of chains, the re-linked tracks.

Choice: candidates are gated first by time, by speed (``max_speed_mps`` over the gap, plus 1 m of
slack for the end states' error) and by the Mahalanobis gate ``gate_chi2`` (on the 4-dof or, with
the flow, 2-dof statistic), so only a few pairs per tracklet reach the visibility test.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from socialfg.graph.noise import wnoa_covariance
from socialfg.pipeline.smoother_tracklets import Tracklet

SPEED_SLACK_M = 1.0  # metres added to max_speed * gap in the speed gate (end-state error, body size)


def hermite(p0: NDArray, v0: NDArray, p1: NDArray, v1: NDArray, gap: float, tau: NDArray) -> NDArray:
    r"""Cubic Hermite curve from (p0, v0) to (p1, v1) over ``gap`` seconds at times ``tau`` (s after
    the start): the WNOA (constant-velocity prior) posterior mean between two known states.

    Returns:
        (len(tau), 2) float64, metres.
    """
    s = np.asarray(tau, dtype=np.float64)[:, None] / gap
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * gap * v0 + h01 * p1 + h11 * gap * v1


class CrowdFlow:
    r"""The crowd's velocity field from every tracklet's detections.

    At step :math:`k`, point :math:`p` and for a person of velocity :math:`v`,

    .. math::
        u(k, p) = \frac{\sum_i w_i v_i}{\sum_i w_i},\qquad
        w_i = \exp\Big(-\frac{|p - z_i|^2}{2\sigma^2} - \frac{|v - v_i|^2}{2\sigma_v^2}\Big)

    over the detections :math:`z_i` of step :math:`k`, :math:`v_i` their tracklet's velocity there
    (a centred difference over ``half_window`` steps each side). The velocity kernel keeps the
    people walking the other way (a bidirectional corridor) out of a person's flow.

    Choice: a hidden person walks with the people around them who walk their way (the strong ties
    of paper §Social Ties, here read from the crowd's motion instead of a learned histogram); in a
    dense flow this predicts them across a gap better than their own last velocity. It is the
    cheap, built-in-factor stand-in for tie factors on bridged stretches: a velocity prior.
    """

    def __init__(self, tracklets: Sequence[Tracklet], times: NDArray, *, sigma_m: float, sigma_v: float = np.inf,
                 half_window: int = 8):
        n = len(times)
        pos: list[list[NDArray]] = [[] for _ in range(n)]
        vel: list[list[NDArray]] = [[] for _ in range(n)]
        own: list[list[int]] = [[] for _ in range(n)]
        for i, tr in enumerate(tracklets):
            if tr.hits < 2:
                continue
            for j, s in enumerate(tr.steps.tolist()):
                lo, hi = max(0, j - half_window), min(tr.hits - 1, j + half_window)
                dt = times[tr.steps[hi]] - times[tr.steps[lo]]
                if dt <= 0:
                    continue
                pos[s].append(tr.z[j])
                vel[s].append((tr.z[hi] - tr.z[lo]) / dt)
                own[s].append(i)
        self.pos = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in pos]
        self.vel = [np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in vel]
        self.own = [np.asarray(o, dtype=np.int64) for o in own]
        self.inv_two_sig2 = 1.0 / (2.0 * sigma_m**2)
        self.inv_two_sigv2 = 1.0 / (2.0 * sigma_v**2)

    def at(self, k: int, p: NDArray, exclude: tuple[int, ...] = (), v: NDArray | None = None
           ) -> tuple[NDArray, float]:
        """Flow velocity (2,) m/s at point ``p`` of step ``k`` and its total weight (number of
        neighbours, kernel-weighted), ignoring the tracklets in ``exclude``."""
        if len(self.pos[k]) == 0:
            return np.zeros(2), 0.0
        e = np.sum((self.pos[k] - p) ** 2, axis=1) * self.inv_two_sig2
        if v is not None and self.inv_two_sigv2 > 0:
            e = e + np.sum((self.vel[k] - v) ** 2, axis=1) * self.inv_two_sigv2
        w = np.exp(-e)
        for e in exclude:
            w[self.own[k] == e] = 0.0
        tot = float(w.sum())
        if tot < 1e-9:
            return np.zeros(2), 0.0
        return w @ self.vel[k] / tot, tot

    def bridge(self, p0: NDArray, v0: NDArray, k0: int, k1: int, times: NDArray, *, own_weight: float,
               exclude: tuple[int, ...] = ()) -> NDArray:
        """Positions (k1 - k0, 2) at steps k0+1 .. k1 of a person leaving ``p0`` with velocity ``v0``
        at step ``k0`` who walks with the flow: velocity = (own_weight v0 + W u) / (own_weight + W)."""
        out = np.empty((k1 - k0, 2))
        p = np.asarray(p0, dtype=np.float64).copy()
        for n, k in enumerate(range(k0 + 1, k1 + 1)):
            u, w = self.at(k - 1, p, exclude, v0)
            v = (own_weight * v0 + w * u) / (own_weight + w)
            p = p + v * (times[k] - times[k - 1])
            out[n] = p
        return out


def link_costs(tracklets: Sequence[Tracklet], times: NDArray, free_depth: Callable[[int, NDArray], NDArray], *,
               qc: float, max_gap_s: float, max_speed_mps: float, gate_chi2: float, free_tol_m: float,
               free_penalty: float, min_hits: int, flow: CrowdFlow | None = None, flow_own_weight: float = 1.0,
               flow_qc: float = 0.02) -> list[tuple[int, int, float]]:
    """Every admissible link A -> B and its cost (module docstring).

    Args:
        tracklets: stage 1's tracklets (states at both ends set).
        times: (T,) float64 seconds of the steps.
        free_depth: ``free_depth(k, pos (n, 2))`` -> (n,) metres how deep each point lies inside
            the space scan ``k`` saw free (0 where unseen or off its grid).
        qc: WNOA spectral density across the gap, m^2/s^3.
        max_gap_s: longest gap bridged, seconds.
        max_speed_mps: speed gate, m/s.
        gate_chi2: 4-dof Mahalanobis gate on the end-to-start state difference.
        free_tol_m: the bridge may cut this deep into seen-free space without cost, metres.
        free_penalty: cost per scan deeper than that.
        min_hits: tracklets with fewer detections take no part.
        flow: the crowd flow (None: constant-velocity prediction over position and velocity).
        flow_own_weight: :meth:`CrowdFlow.bridge`'s weight of A's own velocity.
        flow_qc: position variance growth along the flow, m^2/s.
    Returns:
        ``(a, b, cost)`` triples.
    """
    idx = [i for i, tr in enumerate(tracklets) if tr.hits >= min_hits]
    if len(idx) < 2:
        return []
    t_end = np.array([times[tracklets[i].steps[-1]] for i in idx])
    t_start = np.array([times[tracklets[i].steps[0]] for i in idx])
    p_end = np.array([tracklets[i].end[:2] for i in idx])
    p_start = np.array([tracklets[i].start[:2] for i in idx])
    gap = t_start[None, :] - t_end[:, None]  # (A, B)
    dist = np.linalg.norm(p_start[None, :, :] - p_end[:, None, :], axis=-1)
    ok = (gap > 1e-9) & (gap <= max_gap_s + 1e-9) & (dist <= max_speed_mps * gap + SPEED_SLACK_M)
    out = []
    for ia, ib in zip(*np.nonzero(ok)):
        a, b = tracklets[idx[ia]], tracklets[idx[ib]]
        g = float(gap[ia, ib])
        k0, k1 = int(a.steps[-1]), int(b.steps[0])
        f = np.eye(4)
        f[0, 2] = f[1, 3] = g
        d = b.start - f @ a.end
        s = f @ a.end_cov @ f.T + wnoa_covariance(qc, g) + b.start_cov
        if flow is not None:
            path = flow.bridge(a.end[:2], a.end[2:], k0, k1, times, own_weight=flow_own_weight,
                               exclude=(idx[ia], idx[ib]))
            d = b.start[:2] - path[-1]
            s = a.end_cov[:2, :2] + b.start_cov[:2, :2] + np.eye(2) * flow_qc * g
        m2 = float(d @ np.linalg.solve(s, d))
        if m2 > gate_chi2:
            continue
        cost = m2 + float(np.linalg.slogdet(s)[1])
        if k1 - k0 > 1 and free_penalty > 0:
            ks = np.arange(k0 + 1, k1)
            path = hermite(a.end[:2], a.end[2:], b.start[:2], b.start[2:], g, times[ks] - times[k0])
            depth = np.array([free_depth(int(k), q[None])[0] for k, q in zip(ks, path)])
            cost += free_penalty * int(np.sum(depth > free_tol_m))
        out.append((idx[ia], idx[ib], cost))
    return out


def link_chains(n: int, links: Sequence[tuple[int, int, float]], *, cost_max: float) -> list[list[int]]:
    """Chains of tracklet indices from the links chosen by one assignment (module docstring).

    Args:
        n: number of tracklets.
        links: ``(a, b, cost)`` candidates, ``a`` ending before ``b`` starts.
        cost_max: links costing this or more are not made.
    Returns:
        Every tracklet in exactly one chain, each chain in time order; chains sorted by their first
        tracklet.
    """
    nxt = np.full(n, -1, np.int64)
    cand = [(a, b, c) for a, b, c in links if c < cost_max]
    if cand:
        ends = sorted({a for a, _, _ in cand})
        starts = sorted({b for _, b, _ in cand})
        ri = {a: i for i, a in enumerate(ends)}
        ci = {b: j for j, b in enumerate(starts)}
        m = np.full((len(ends), len(starts)), 0.0)  # savings; 0 = no link
        for a, b, c in cand:
            m[ri[a], ci[b]] = max(m[ri[a], ci[b]], cost_max - c)
        rows, cols = linear_sum_assignment(m, maximize=True)
        for r, c in zip(rows, cols):
            if m[r, c] > 0:
                nxt[ends[r]] = starts[c]
    has_prev = np.zeros(n, bool)
    has_prev[nxt[nxt >= 0]] = True
    chains = []
    for i in range(n):
        if has_prev[i]:
            continue
        chain = [i]
        while nxt[chain[-1]] >= 0:
            chain.append(int(nxt[chain[-1]]))
        chains.append(chain)
    return chains

