"""The offline smoother: hand-made recordings with known answers (socialfg.pipeline.smoother)."""
from __future__ import annotations

import numpy as np
import pytest

from socialfg.config import Config, GraphConfig
from socialfg.errors import InputError
from socialfg.graph.noise import wnoa_covariance
from socialfg.graph.tracker import GraphTracker
from socialfg.pipeline.smoother import OfflineConfig, OfflineSmoother, SmootherInput
from socialfg.pipeline.smoother_graph import Span, smooth_spans
from socialfg.types import BlindSpotGrid, Detections, GridSpec, Tracks, TrackStatus

DT = 0.0625  # s, HERMES' 16 Hz
GRID = GridSpec.around(np.zeros(2), half_size_m=8.0, cells_per_m=8.0)


def _blind(shadows: list[tuple[float, float, float, float]]) -> BlindSpotGrid:
    """Everything seen free except the rectangles ``(x0, x1, y0, y1)`` (metres), which are unseen."""
    c = GRID.centers()
    unseen = np.zeros(GRID.shape, bool)
    for x0, x1, y0, y1 in shadows:
        unseen |= (c[..., 0] >= x0) & (c[..., 0] <= x1) & (c[..., 1] >= y0) & (c[..., 1] <= y1)
    return BlindSpotGrid(GRID, unseen.astype(np.float64), ~unseen)


def _steps(people: list[np.ndarray], visible: list[np.ndarray], *, noise_m: float, rng: np.random.Generator,
           shadows: list[tuple[float, float, float, float]]) -> list[SmootherInput]:
    """One SmootherInput per step from true positions (P arrays (T, 2)) and visibility (P arrays (T,))."""
    blind = _blind(shadows)
    out = []
    for k in range(len(people[0])):
        z = [p[k] + rng.normal(0.0, noise_m, 2) for p, v in zip(people, visible) if v[k]]
        z = np.asarray(z, dtype=np.float64).reshape(-1, 2)
        m = len(z)
        det = Detections(k * DT, z, np.zeros((m, 2)), np.broadcast_to(np.eye(2) * noise_m**2, (m, 2, 2)),
                         np.ones(m), np.full(m, -1))
        out.append(SmootherInput(k * DT, det, blind))
    return out


def _walk(start, vel, n: int) -> np.ndarray:
    return np.asarray(start, dtype=np.float64) + np.arange(n)[:, None] * DT * np.asarray(vel, dtype=np.float64)


def _near(tr: Tracks, p: np.ndarray, radius: float = 0.4) -> int | None:
    if len(tr) == 0:
        return None
    d = np.linalg.norm(tr.pos - p, axis=1)
    return int(tr.track_id[np.argmin(d)]) if d.min() < radius else None


@pytest.mark.parametrize("hidden_s", [2.0, 2.5], ids=["2s_tracklet_coasts", "2.5s_relinked"])
def test_occluded_walker_is_bridged_on_the_true_line(hidden_s):
    """Without detections behind an occluder for 2 s (bridged by the flow pass of stage 1) or 2.5 s
    (longer than a tracklet coasts: re-linked in stage 2): one identity, BRIDGED on the line."""
    n = 128  # 8 s
    true = _walk([-4.0, 0.0], [1.0, 0.0], n)
    t = np.arange(n) * DT
    hidden = (t >= 3.0) & (t < 3.0 + hidden_s)  # x in [-1, -1 + hidden_s)
    steps = _steps([true], [~hidden], noise_m=0.03, rng=np.random.default_rng(1),
                   shadows=[(-1.2, hidden_s - 0.8, -0.6, 0.6)])
    out = OfflineSmoother(Config()).smooth(steps)
    assert len(out) == n
    ids = {int(i) for tr in out for i in tr.track_id}
    assert ids == {1}
    for k in np.flatnonzero(hidden):
        assert out[k].status.tolist() == [TrackStatus.BRIDGED]
        assert np.linalg.norm(out[k].pos[0] - true[k]) < 0.2
        assert out[k].age_s[0] == pytest.approx(t[k] - t[np.flatnonzero(~hidden & (t < t[k]))[-1]])
    detected = np.flatnonzero(~hidden)
    assert all(out[k].status.tolist() == [TrackStatus.CONFIRMED] for k in detected)
    assert out[-1].hits[0] == len(detected)


def test_people_crossing_while_occluded_keep_their_identities():
    """Two people cross behind an occluder (both unseen for 2.5 s, longer than a tracklet coasts, so
    the re-linking decides): each keeps its own track, because each re-appears where its own
    velocity predicts and no visible neighbour pulls it elsewhere."""
    n = 128
    a = _walk([-4.0, -2.0], [1.0, 0.5], n)  # the paths cross at (0, 0) at t = 4 s
    b = _walk([-4.0, 2.0], [1.0, -0.5], n)
    t = np.arange(n) * DT
    hidden = (t >= 2.75) & (t < 5.25)
    steps = _steps([a, b], [~hidden, ~hidden], noise_m=0.03, rng=np.random.default_rng(2),
                   shadows=[(-1.6, 1.6, -0.9, 0.9)])
    out = OfflineSmoother(Config()).smooth(steps)
    before, after = int(np.searchsorted(t, 2.5)), int(np.searchsorted(t, 5.75))
    id_a, id_b = _near(out[before], a[before]), _near(out[before], b[before])
    assert id_a is not None and id_b is not None and id_a != id_b
    assert _near(out[after], a[after]) == id_a
    assert _near(out[after], b[after]) == id_b


@pytest.mark.parametrize("case", ["far_away", "through_seen_free_space"])
def test_track_ending_in_seen_free_space_is_not_bridged(case):
    """A walker vanishes at t = 3 s where the LiDAR sees free space; a new person appears later,
    far away or on the first's predicted path after it crossed seen-free space: two tracks."""
    n = 112
    t = np.arange(n) * DT
    a = _walk([-4.0, 0.0], [1.0, 0.0], n)
    if case == "far_away":
        b = np.c_[np.full(n, 3.0), 3.0 - (t - 4.0)]  # appears at t = 4 s at (3, 3), 3.6 m off
        seen_b = t >= 4.0
    else:
        b = a.copy()  # exactly where the first would be, 1.5 s later: no occluder in between
        seen_b = t >= 4.5
    steps = _steps([a, b], [t < 3.0, seen_b], noise_m=0.03, rng=np.random.default_rng(3), shadows=[])
    out = OfflineSmoother(Config()).smooth(steps)
    k_a, k_b = int(np.searchsorted(t, 2.5)), int(np.searchsorted(t, 6.0))
    id_a, id_b = _near(out[k_a], a[k_a]), _near(out[k_b], b[k_b])
    assert id_a is not None and id_b is not None and id_a != id_b
    assert not any(TrackStatus.BRIDGED in tr.status[tr.track_id == id_a] for tr in out)


def test_detection_free_recording_gives_empty_tracks():
    steps = _steps([np.zeros((20, 2))], [np.zeros(20, bool)], noise_m=0.0, rng=np.random.default_rng(0), shadows=[])
    out = OfflineSmoother(Config()).smooth(steps)
    assert len(out) == 20 and all(len(tr) == 0 for tr in out)
    assert [tr.t for tr in out] == [s.t for s in steps]
    assert OfflineSmoother(Config()).smooth([]) == []


def test_smoothed_positions_beat_the_online_graph_tracker():
    """Noisy straight walk, always detected: with hindsight the detected positions are closer to
    the truth than the online GraphTracker's (RMS over the steps both have)."""
    n = 96
    true = _walk([-3.0, -1.0], [1.2, 0.3], n)
    steps = _steps([true], [np.ones(n, bool)], noise_m=0.15, rng=np.random.default_rng(4), shadows=[])
    cfg = Config()
    online = GraphTracker(cfg.tracking, cfg.graph, cfg.ties, None)
    err_on, err_off = [], []
    for k, (s, tr) in enumerate(zip(steps, OfflineSmoother(cfg).smooth(steps))):
        on = online.step(s.detections, t=s.t, blind=s.blind)
        if len(on) and len(tr):
            err_on.append(np.linalg.norm(on.pos[0] - true[k]))
            err_off.append(np.linalg.norm(tr.pos[0] - true[k]))
    assert len(err_off) > n - 5
    rms_on, rms_off = np.sqrt(np.mean(np.square(err_on))), np.sqrt(np.mean(np.square(err_off)))
    assert rms_off < rms_on, (rms_off, rms_on)


def _rts(z: np.ndarray, times: np.ndarray, *, qc: float, sigma_z: float, sigma_v0: float):
    """Kalman filter + Rauch-Tung-Striebel smoother, CV model, the graph's prior (first detection,
    zero-mean velocity prior); NaN rows of ``z`` are missed detections."""
    n = len(z)
    h = np.hstack([np.eye(2), np.zeros((2, 2))])
    r = np.eye(2) * sigma_z**2
    xf, pf, xp, pp = np.zeros((n, 4)), np.zeros((n, 4, 4)), np.zeros((n, 4)), np.zeros((n, 4, 4))
    for k in range(n):
        if k == 0:  # a diffuse position prior updated by the first detection, exactly
            xf[0], pf[0] = np.r_[z[0], 0.0, 0.0], np.diag([sigma_z**2, sigma_z**2, sigma_v0**2, sigma_v0**2])
            continue
        if k:
            dt = times[k] - times[k - 1]
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            xp[k], pp[k] = f @ xf[k - 1], f @ pf[k - 1] @ f.T + wnoa_covariance(qc, dt)
        xf[k], pf[k] = xp[k], pp[k]
        if np.isfinite(z[k, 0]):
            s = h @ pp[k] @ h.T + r
            g = pp[k] @ h.T @ np.linalg.inv(s)
            xf[k] = xp[k] + g @ (z[k] - h @ xp[k])
            pf[k] = (np.eye(4) - g @ h) @ pp[k]
    xs, ps = xf.copy(), pf.copy()
    for k in range(n - 2, -1, -1):
        dt = times[k + 1] - times[k]
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        c = pf[k] @ f.T @ np.linalg.inv(pp[k + 1])
        xs[k] = xf[k] + c @ (xs[k + 1] - xp[k + 1])
        ps[k] = pf[k] + c @ (ps[k + 1] - pp[k + 1]) @ c.T
    return xs, ps


def test_graph_smoothing_equals_rts_on_a_linear_gaussian_track():
    """Gaussian detections (no m-estimator), WNOA motion: the GTSAM solution and marginals are the
    Kalman RTS smoother's."""
    rng = np.random.default_rng(5)
    n = 60
    times = np.cumsum(rng.uniform(0.05, 0.1, n))
    true = np.c_[np.sin(times), 0.5 * times]
    z = true + rng.normal(0.0, 0.1, (n, 2))
    z[20:31] = np.nan  # a bridged stretch
    init = np.c_[np.nan_to_num(z, nan=0.0), np.zeros((n, 2))]
    graph = GraphConfig(robust="none", detection_sigma_m=0.1)
    sm = smooth_spans([Span(0, z, init)], times, graph=graph, qc=0.3, vel_prior_sigma=2.0, max_iter=20)[0]
    xs, ps = _rts(z, times, qc=0.3, sigma_z=0.1, sigma_v0=2.0)
    np.testing.assert_allclose(sm.pos, xs[:, :2], atol=1e-6)
    np.testing.assert_allclose(sm.vel, xs[:, 2:], atol=1e-6)
    np.testing.assert_allclose(sm.cov, ps, atol=1e-6)


def test_times_must_strictly_increase():
    steps = _steps([np.zeros((3, 2))], [np.ones(3, bool)], noise_m=0.0, rng=np.random.default_rng(0), shadows=[])
    bad = [steps[0], steps[1], SmootherInput(steps[1].t, steps[2].detections, steps[2].blind)]
    with pytest.raises(InputError, match="strictly increase"):
        OfflineSmoother(Config()).smooth(bad)


def test_offline_config_rejects_bad_values():
    with pytest.raises(InputError):
        OfflineConfig(max_gap_s=-1.0)


def test_min_travel_drops_the_post_and_keeps_the_walker_with_its_still_start():
    """offline.min_travel_m (a recorded bag's motion confirmation, with hindsight): a post detected
    in every scan is dropped; a person who stands 2 s, then walks, keeps the whole track, the
    still start included (the online rule cannot confirm those first scans)."""
    import dataclasses

    n = 96  # 6 s
    post = np.tile([2.0, 2.0], (n, 1))
    walker = np.vstack([np.tile([-3.0, -1.0], (32, 1)), _walk([-3.0, -1.0], [1.0, 0.0], n - 32)])
    steps = _steps([post, walker], [np.ones(n, bool)] * 2, noise_m=0.02, rng=np.random.default_rng(4), shadows=[])
    cfg = Config()
    kept = OfflineSmoother(cfg).smooth(steps)
    assert {_near(kept[k], post[k]) for k in range(n)} - {None}  # without the rule the post is a track
    moving = dataclasses.replace(cfg.offline, min_travel_m=0.3)
    out = OfflineSmoother(cfg, moving).smooth(steps)
    assert all(_near(out[k], post[k]) is None for k in range(n))
    ids = {_near(out[k], walker[k]) for k in range(n)}
    assert len(ids) == 1 and None not in ids  # every scan, the still first 2 s included


def test_travel_is_the_farthest_detection_from_the_first():
    from socialfg.pipeline.smoother import travel_m
    from socialfg.pipeline.smoother_tracklets import Tracklet

    def tr(z):
        z = np.asarray(z, dtype=np.float64)
        return Tracklet(np.arange(len(z)), z, np.zeros(4), np.eye(4), np.zeros(4), np.eye(4))

    assert travel_m([tr([[0, 0], [0.1, 0], [0.05, 0.05]]), tr([[0, 0.4], [0.2, 0]])]) == pytest.approx(0.4)
    assert travel_m([tr([[1.0, 1.0]])]) == 0.0


def test_occlusion_factors_that_drag_detections_are_dropped():
    """A walker detected at y = 0.3 but for three scans in the middle, where the scan (a missed
    return: a dropout on the person) says the whole space down to y = -1.2 is free. The occlusion
    factors alone pull the undetected states out of that space and drag the detected ones 0.7 m
    off their detections (the fault found on the real bag positive_6); with the shift bound the
    track keeps the solution without them, on its detections."""
    from socialfg.pipeline.smoother_spans import Visibility

    n = 30
    times = np.arange(n) * 0.133
    line = np.c_[5.0 - 0.9 * times, np.full(n, 0.3)]
    z = line.copy()
    z[[14, 15, 16]] = np.nan
    init = np.c_[line, np.tile([-0.9, 0.0], (n, 1))]
    view = Visibility([_blind([(-8.0, 8.0, -8.0, -1.2)])] * n)

    def solve(occlusion: bool, max_shift: float) -> np.ndarray:
        return smooth_spans([Span(0, z, init)], times, graph=GraphConfig(), qc=0.02, vel_prior_sigma=2.0,
                            max_iter=10, occlusion=view.surface if occlusion else None, depth=view.depth,
                            occlusion_max_shift_m=max_shift)[0].pos

    seen = np.isfinite(z[:, 0])
    unbounded = solve(True, np.inf)
    assert np.abs(unbounded[seen, 1] - 0.3).max() > 0.5  # the defect the bound guards against
    np.testing.assert_allclose(solve(True, 0.3), solve(False, np.inf), atol=1e-9)
    np.testing.assert_allclose(solve(True, 0.3)[:, 1], 0.3, atol=1e-6)


def _dets(t: float, z: np.ndarray, score: float) -> Detections:
    z = np.asarray(z, dtype=np.float64).reshape(-1, 2)
    m = len(z)
    return Detections(t, z, np.zeros((m, 2)), np.broadcast_to(np.eye(2) * 0.01, (m, 2, 2)), np.full(m, score),
                      np.full(m, -1))


@pytest.mark.parametrize("weak_score", [0.2, 1.0], ids=["weak_on", "weak_off"])
def test_weak_detections_extend_a_track_and_never_start_one(weak_score):
    """A walker whose detections score 0.3 (below the 0.5 threshold) for 1.5 s mid-recording, and a
    post 3 m away scoring 0.3 in every scan. With weak detections on, the walker's track takes its
    weak detections (CONFIRMED on them, one identity), and the post, near no track, never becomes
    one; off, the stretch is only bridged."""
    n = 96  # 6 s
    true = _walk([-3.0, 0.0], [1.0, 0.0], n)
    post = np.array([0.0, 3.0])
    t = np.arange(n) * DT
    faint = (t >= 2.0) & (t < 3.5)
    rng = np.random.default_rng(3)
    blind = _blind([(-8.0, 8.0, -8.0, 8.0)])  # nothing seen free: no visibility rule interferes
    steps = []
    for k in range(n):
        z = true[k] + rng.normal(0.0, 0.03, 2)
        strong = _dets(t[k], z[None] if not faint[k] else np.zeros((0, 2)), 0.9)
        weak = _dets(t[k], np.vstack([post, z]) if faint[k] else post[None], 0.3)
        steps.append(SmootherInput(t[k], strong, blind, weak))
    out = OfflineSmoother(Config(), OfflineConfig(weak_score=weak_score)).smooth(steps)
    assert {int(i) for tr in out for i in tr.track_id} == {1}
    assert all(_near(tr, post, 1.0) is None for tr in out)
    want = TrackStatus.CONFIRMED if weak_score < 0.5 else TrackStatus.BRIDGED
    for k in np.flatnonzero(faint):
        assert out[k].status.tolist() == [want]
        assert np.linalg.norm(out[k].pos[0] - true[k]) < 0.15
    assert out[-1].hits[0] == (n if weak_score < 0.5 else int((~faint).sum()))


def test_a_weak_detection_outside_the_gate_is_not_taken():
    from socialfg.pipeline.smoother_tracklets import extend_with_weak

    x = np.array([[0.0, 0.0, 1.0, 0.0], [5.0, 0.0, 0.0, 0.0]])
    p = np.broadcast_to(np.diag([0.04, 0.04, 0.25, 0.25]), (2, 4, 4)).copy()
    r = np.eye(2) * 0.04
    weak = np.array([[0.1, 0.05], [5.0, 2.0]])  # near the first filter; 2 m (7 sigma) off the second
    got, zw = extend_with_weak(x, p, np.array([0, 1]), weak, r, gate_chi2=9.21)
    assert got.tolist() == [0]
    assert np.allclose(zw, [[0.1, 0.05]])
    assert 0.0 < x[0, 0] < 0.1 and x[1, 0] == 5.0  # the first filter moved towards it, the second did not


def test_weak_detections_near_a_detected_person_are_that_persons():
    """The weak detections a scan offers: at or above weak_score, and beyond the exclusion radius of
    every detection above the threshold (a weak peak 0.4 m from a detected person is their other leg)."""
    from socialfg.pipeline.smoother import weak_detections

    strong = np.array([[0.0, 0.0]])
    weak = _dets(0.0, np.array([[0.4, 0.0], [2.0, 0.0], [3.0, 0.0]]), 0.3)
    weak = Detections(0.0, weak.pos, weak.vel, weak.cov, np.array([0.3, 0.3, 0.05]), weak.track_id)
    step = SmootherInput(0.0, _dets(0.0, strong, 0.9), None, weak)
    got = weak_detections(step, strong, min_score=0.1, exclusion_m=0.6)
    assert got.tolist() == [[2.0, 0.0]]
    assert weak_detections(step, strong, min_score=0.1, exclusion_m=0.0).tolist() == [[0.4, 0.0], [2.0, 0.0]]
    assert weak_detections(SmootherInput(0.0, step.detections, None), strong, min_score=0.1,
                           exclusion_m=0.6).shape == (0, 2)
