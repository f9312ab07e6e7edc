r"""Offline smoother, stage 1: tracklets, pieces of track from a forward pass over the recording.

A constant-velocity Kalman filter per tracklet (:mod:`socialfg.tracking.kalman`, process noise of
spectral density ``qc``), gated assignment of each scan's detections (:func:`assign`), a new
tracklet per unmatched detection. There is no confirmation: every detection belongs to a tracklet,
and clutter is removed later by the length of the re-linked track. A tracklet ends once its last
detection is older than ``max_miss_s``, or once it has spent ``max_miss_in_view_s`` predicted where
its scans saw free space (VanillaMOT's deletion rule (b): the person would have been seen).

The smoother runs this pass several times (``OfflineConfig.flow_passes``): first with a short
``max_miss_s``, then with a longer one where a coasting tracklet moves with the crowd around it,
the flow of the previous pass's tracklets (:class:`~socialfg.pipeline.relink.CrowdFlow`), the way
the online fg tracker's tie factors carry a coasting track along with its neighbours.

Each tracklet carries the two states the re-linking needs, with their covariances: at its last
detection the forward filter's (the smoothed state there), at its first detection a backward
filter's (:func:`backward_start_states`: the same filter run in reverse time over the tracklet's
detections, the smoothed state there).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from socialfg.tracking import MotionModel, mahalanobis_sq, predict, update

_CV = MotionModel("cv")
_FLIP = np.diag([1.0, 1.0, -1.0, -1.0])  # (p, v) -> (p, -v): the state in reverse time


@dataclass
class Tracklet:
    """One tracklet: its detections and the states at both ends.

    Attributes:
        steps: (n,) int64 increasing step indices with a detection.
        z: (n, 2) float64, metres, world frame: those detections.
        start, end: (4,) float64 (x, y m; vx, vy m/s) at the first and the last detection.
        start_cov, end_cov: (4, 4) float64 their covariances (SI units).
    """

    steps: NDArray
    z: NDArray
    start: NDArray
    start_cov: NDArray
    end: NDArray
    end_cov: NDArray

    @property
    def hits(self) -> int:
        return len(self.steps)


def _prior(z: NDArray, sigma_z: float, init_vel_std: float) -> tuple[NDArray, NDArray]:
    """States (n, 4) at detections ``z`` (n, 2) with zero velocity, and their (n, 4, 4) covariance."""
    x = np.zeros((len(z), 4))
    x[:, :2] = z
    p0 = np.diag([sigma_z**2, sigma_z**2, init_vel_std**2, init_vel_std**2])
    return x, np.broadcast_to(p0, (len(z), 4, 4)).copy()


def assign(pred: NDArray, s: NDArray, z: NDArray, *, gate_chi2: float) -> tuple[NDArray, NDArray, NDArray]:
    r"""Gated assignment of detections ``z`` (M, 2) to predictions ``pred`` (K, 2) with innovation
    covariances ``s`` (K, 2, 2): minimum summed squared Mahalanobis distance, where leaving a track
    or a detection unmatched costs ``gate_chi2 / 2`` (so a pair is only made below the gate).

    Choice: not :func:`socialfg.tracking.associate`, which first maximises the number of pairs:
    in a dense crowd that hands a missed person's neighbour's detection to the missed person's
    track whenever the neighbour's own track can take some other detection, the swap chains that
    a tracklet must not contain (ground-truth labels of the uo-300 training robots: 10.9 % of the
    detection-to-detection links wrong with it, 9.9 % with this).

    Returns:
        ``pairs`` (n, 2) (track, detection), unmatched tracks, unmatched detections.
    """
    k, m = len(pred), len(z)
    if k == 0 or m == 0:
        return np.zeros((0, 2), np.int64), np.arange(k), np.arange(m)
    cost = mahalanobis_sq(pred, s, z)
    big = 1e9
    full = np.full((k + m, m + k), big)
    full[:k, :m] = np.where(cost <= gate_chi2, cost, big)
    full[:k, m:] = np.where(np.eye(k, dtype=bool), gate_chi2 / 2, big)
    full[k:, :m] = np.where(np.eye(m, dtype=bool), gate_chi2 / 2, big)
    full[k:, m:] = 0.0
    rows, cols = linear_sum_assignment(full)
    ok = (rows < k) & (cols < m)
    pairs = np.stack([rows[ok], cols[ok]], axis=1).astype(np.int64)
    ft = np.setdiff1d(np.arange(k), pairs[:, 0])
    fd = np.setdiff1d(np.arange(m), pairs[:, 1])
    return pairs[np.argsort(pairs[:, 0])], ft, fd


def build_tracklets(times: NDArray, detections: Sequence[NDArray], *, qc: float, sigma_z: float,
                    init_vel_std: float, gate_chi2: float, max_miss_s: float, max_miss_in_view_s: float = np.inf,
                    seen_free: Callable[[int, NDArray], NDArray] | None = None,
                    flow: Callable[[int, NDArray, NDArray], NDArray] | None = None,
                    weak: Sequence[NDArray] | None = None, merge_radius_m: float = 0.0,
                    merge_speed_mps: float = 1.0) -> list[Tracklet]:
    """The forward pass (module docstring).

    Args:
        times: (T,) float64 seconds, strictly increasing.
        detections: T arrays (M_k, 2) float64, metres, world frame.
        qc: CV process noise spectral density, m^2/s^3.
        sigma_z: detection noise, metres.
        init_vel_std: velocity standard deviation of a new tracklet, m/s.
        gate_chi2: Mahalanobis gate on the innovation (2 dof).
        max_miss_s: a tracklet ends when its last detection is older than this, seconds.
        max_miss_in_view_s: ... or when it has spent this long (summed over its unmatched steps)
            predicted where the scan saw free space, seconds (VanillaMOT's rule (b)).
        seen_free: ``seen_free(k, pos (n, 2))`` -> (n,) bool whether scan ``k`` saw each point free;
            None: rule (b) off.
        flow: ``flow(k, pos (n, 2), vel (n, 2))`` -> (n, 2) the velocity a coasting tracklet takes on
            at step ``k`` (the crowd's flow, from a first pass); None: constant velocity.
        weak: T arrays (W_k, 2) of weak detections (scored below the threshold): after the
            detections are assigned, a live tracklet left unmatched may take one of them
            (:func:`extend_with_weak`); a weak detection never starts a tracklet. None: none.
        merge_radius_m: live tracklets that are one person are merged before each assignment
            (:func:`merge_duplicates`, velocities closer than ``merge_speed_mps``); 0: never.
    Returns:
        The tracklets, in order of birth, with ``start``/``start_cov`` still unset (zeros; see
        :func:`backward_start_states`).
    """
    r = np.eye(2) * sigma_z**2
    x, p = np.zeros((0, 4)), np.zeros((0, 4, 4))
    owner = np.zeros(0, np.int64)  # tracklet index of each live filter
    last_t = np.zeros(0)
    in_view = np.zeros(0)  # unmatched seconds spent predicted in seen-free space
    members: list[list[tuple[int, NDArray]]] = []
    end_x: list[NDArray] = []
    end_p: list[NDArray] = []
    for k, (t, z) in enumerate(zip(times, detections)):
        if k and len(x):
            if flow is not None:
                c = np.flatnonzero(last_t < times[k - 1])  # coasting since before the last step
                if len(c):
                    x[c, 2:] = flow(k - 1, x[c, :2], x[c, 2:])
            x, p = predict(x, p, float(t - times[k - 1]), model=_CV, q=qc)
        if merge_radius_m > 0 and len(x) > 1:
            keep = merge_duplicates(x, last_t, owner, members, radius_m=merge_radius_m, speed_mps=merge_speed_mps,
                                    now=float(t), recent_s=2.0 * float(t - times[k - 1]))
            x, p, owner, last_t, in_view = x[keep], p[keep], owner[keep], last_t[keep], in_view[keep]
        pairs, free_t, free_d = assign(x[:, :2], p[:, :2, :2] + r, z, gate_chi2=gate_chi2)
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            x[i], p[i], _, _ = update(x[i], p[i], z[j], r)
            last_t[i] = t
            in_view[i] = 0.0
            _record(members, end_x, end_p, k, owner[i], z[j], x[i], p[i])
        if weak is not None and len(free_t) and len(weak[k]):
            got, zw = extend_with_weak(x, p, free_t, weak[k], r, gate_chi2=gate_chi2)
            last_t[got] = t
            in_view[got] = 0.0
            _record(members, end_x, end_p, k, owner[got], zw, x[got], p[got])
            free_t = np.setdiff1d(free_t, got)
        alive = np.ones(len(x), bool)
        alive[free_t] = t - last_t[free_t] <= max_miss_s + 1e-9
        if seen_free is not None and k and len(free_t):
            in_view[free_t] += np.where(seen_free(k, x[free_t, :2]), t - times[k - 1], 0.0)
            alive[free_t] &= in_view[free_t] <= max_miss_in_view_s + 1e-9
        x, p, owner, last_t, in_view = x[alive], p[alive], owner[alive], last_t[alive], in_view[alive]
        if len(free_d):
            xb, pb = _prior(z[free_d], sigma_z, init_vel_std)
            first = len(members)
            members.extend([[(k, z[j])] for j in free_d.tolist()])
            end_x.extend(xb)
            end_p.extend(pb)
            x, p = np.concatenate([x, xb]), np.concatenate([p, pb])
            owner = np.concatenate([owner, np.arange(first, first + len(free_d))])
            last_t = np.concatenate([last_t, np.full(len(free_d), t)])
            in_view = np.concatenate([in_view, np.zeros(len(free_d))])
    out = []
    for m, xe, pe in zip(members, end_x, end_p):
        if not m:  # merged into another tracklet (merge_duplicates)
            continue
        steps = np.array([s for s, _ in m], dtype=np.int64)
        zz = np.array([zj for _, zj in m], dtype=np.float64).reshape(-1, 2)
        out.append(Tracklet(steps, zz, np.zeros(4), np.zeros((4, 4)), xe, pe))
    return out


def merge_duplicates(x: NDArray, last_t: NDArray, owner: NDArray, members: list, *, radius_m: float,
                     speed_mps: float, now: float, recent_s: float) -> NDArray:
    """Merge live tracklets that are one person; returns the filters to keep (bool mask over ``x``).

    Two filters are one person when both had a detection within ``recent_s`` before ``now``, their
    predicted positions are closer than ``radius_m`` and their velocities differ by less than
    ``speed_mps`` (a walker passing a post, or two people crossing, do not merge): two people's
    bodies cannot stand that close at one velocity, and two tracklets on one person take its
    detections in turn (each coasting through the other's scans), so both survive and the
    smoother would keep two tracks of one person (seen on the real bags: one person's track and a
    second, bridged, 0.0-0.1 m from it for 20 scans).
    Choice: the tracklet with more detections keeps its filter; the other's detections join it
    (where both have one at a step, their mean: the person between the two legs), and the other
    tracklet ends empty (dropped from the output). Pairs are taken closest first, each filter in
    at most one merge per scan.
    """
    keep = np.ones(len(x), bool)
    recent = np.flatnonzero(now - last_t <= recent_s + 1e-9)
    if len(recent) < 2:
        return keep
    d = np.linalg.norm(x[recent, None, :2] - x[None, recent, :2], axis=-1)
    dv = np.linalg.norm(x[recent, None, 2:] - x[None, recent, 2:], axis=-1)
    iu, ju = np.triu_indices(len(recent), k=1)
    close = np.flatnonzero((d[iu, ju] < radius_m) & (dv[iu, ju] < speed_mps))
    close = close[np.argsort(d[iu[close], ju[close]], kind="stable")]  # closest pairs first
    for a, b in zip(recent[iu[close]].tolist(), recent[ju[close]].tolist()):
        if not (keep[a] and keep[b]):
            continue
        ka, kb = int(owner[a]), int(owner[b])
        if len(members[kb]) > len(members[ka]):
            a, b, ka, kb = b, a, kb, ka
        by_step: dict[int, list] = {}
        for s_, z in members[ka] + members[kb]:
            by_step.setdefault(s_, []).append(z)
        members[ka] = [(s_, np.mean(zs, axis=0)) for s_, zs in sorted(by_step.items())]
        members[kb] = []
        last_t[a] = max(last_t[a], last_t[b])
        keep[b] = False
    return keep


def _record(members: list, end_x: list, end_p: list, k: int, owners: NDArray, z: NDArray, x: NDArray,
            p: NDArray) -> None:
    """Step ``k``'s detections ``z`` join their tracklets ``owners``, whose end states become ``x``, ``p``."""
    for a, zj, xi, pi in zip(owners.tolist(), z, x, p):
        members[a].append((k, zj))
        end_x[a], end_p[a] = xi.copy(), pi.copy()


def extend_with_weak(x: NDArray, p: NDArray, free_t: NDArray, weak: NDArray, r: NDArray, *, gate_chi2: float
                     ) -> tuple[NDArray, NDArray]:
    """The second association of one scan: live filters ``free_t`` that no detection matched take
    weak detections (``weak`` (W, 2), scored below the threshold) by the same gated assignment, and
    are updated with them (``x``, ``p`` in place).

    Choice (after ByteTrack, Zhang et al., ECCV 2022, which associates low-score boxes to the tracks
    the high-score ones left unmatched): a person half hidden behind another scores low in the scan
    where they are least visible; near a tracklet's prediction such a detection is far more likely
    that person than clutter, and away from every tracklet it is dropped, so it adds detections to
    tracks without adding tracks.

    Returns:
        The filters updated (indices into ``x``) and the weak detections (n, 2) they took.
    """
    pairs, _, _ = assign(x[free_t, :2], p[free_t, :2, :2] + r, weak, gate_chi2=gate_chi2)
    got = free_t[pairs[:, 0]]
    zw = weak[pairs[:, 1]]
    if len(got):
        x[got], p[got], _, _ = update(x[got], p[got], zw, r)
    return got, zw


def backward_start_states(tracklets: list[Tracklet], times: NDArray, *, qc: float, sigma_z: float,
                          init_vel_std: float) -> None:
    """Fill each tracklet's ``start``/``start_cov``: the CV filter run backwards in time over its
    detections, batched over tracklets step by step (in place).

    In reverse time the state is :math:`(p, -v)`, which follows the same CV model (the WNOA prior
    is symmetric in time); the result is flipped back to :math:`(p, v)`.
    """
    if not tracklets:
        return
    r = np.eye(2) * sigma_z**2
    first = np.array([tr.steps[0] for tr in tracklets])
    last = np.array([tr.steps[-1] for tr in tracklets])
    n_steps = len(times)
    det_i: list[list[int]] = [[] for _ in range(n_steps)]
    det_z: list[list[NDArray]] = [[] for _ in range(n_steps)]
    for i, tr in enumerate(tracklets):
        for s, z in zip(tr.steps.tolist(), tr.z):
            det_i[s].append(i)
            det_z[s].append(z)
    x, p = np.zeros((len(tracklets), 4)), np.zeros((len(tracklets), 4, 4))
    active = np.zeros(len(tracklets), bool)
    for k in range(int(last.max()), int(first.min()) - 1, -1):
        if active.any():
            a = np.flatnonzero(active)
            x[a], p[a] = predict(x[a], p[a], float(times[k + 1] - times[k]), model=_CV, q=qc)
        if det_i[k]:
            i = np.array(det_i[k], dtype=np.int64)
            z = np.array(det_z[k], dtype=np.float64)
            new = ~active[i]
            if new.any():
                x[i[new]], p[i[new]] = _prior(z[new], sigma_z, init_vel_std)
                active[i[new]] = True
            if (~new).any():
                u = i[~new]
                x[u], p[u], _, _ = update(x[u], p[u], z[~new], r)
        done = np.flatnonzero(active & (first == k))
        for i in done.tolist():
            tracklets[i].start = _FLIP @ x[i]
            tracklets[i].start_cov = _FLIP @ p[i] @ _FLIP
        active[done] = False
