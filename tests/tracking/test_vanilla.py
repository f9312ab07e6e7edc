"""Vanilla-MOT: birth, identities through a crossing, coasting through occlusion, deletion."""
import dataclasses

import numpy as np
import pytest

from socialfg.config import TrackingConfig
from socialfg.errors import InputError
from socialfg.tracking import MotScorer, Tracker, VanillaMOT
from socialfg.types import TrackStatus

CFG = TrackingConfig(birth_hits=3)  # the tests count frames from a 3-hit birth


def tracker(**changes) -> VanillaMOT:
    return VanillaMOT(dataclasses.replace(CFG, **changes))


def test_is_a_tracker():
    assert isinstance(tracker(), Tracker)


def test_birth_after_n_hits_within_the_window(make_detections):
    trk = tracker(birth_hits=3)  # 3 hits within birth_window 5
    out = [trk.step(make_detections(0.1 * k, [[1.0, 2.0]]), t=0.1 * k) for k in range(4)]
    assert [len(o) for o in out] == [0, 0, 1, 1]
    assert out[2].track_id.tolist() == [1] and out[2].hits.tolist() == [3]
    assert out[2].status.tolist() == [TrackStatus.CONFIRMED]
    assert out[2].cov.shape == (1, 4, 4)

    # hits at frames 0, 2, 4: confirmed on frame 4 (3 hits in 5 frames)
    trk = tracker(birth_hits=3)
    seen = {0, 2, 4}
    lens = [len(trk.step(make_detections(0.1 * k, [[1.0, 2.0]] if k in seen else []), t=0.1 * k))
            for k in range(5)]
    assert lens == [0, 0, 0, 0, 1]

    # hits at frames 0, 3: only 2 hits in the window, deleted at frame 4; frame 5 births anew
    trk = tracker(birth_hits=3)
    for k in range(7):
        dets = make_detections(0.1 * k, [[1.0, 2.0]] if k in (0, 3, 5) else [])
        assert len(trk.step(dets, t=0.1 * k)) == 0
        if k == 4:
            assert trk.n_tentative == 0
    assert trk.n_tentative == 1

    # birth_hits = 1 confirms at once
    assert len(tracker(birth_hits=1).step(make_detections(0.0, [[0.0, 0.0]]), t=0.0)) == 1


def test_one_frame_clutter_is_never_published(make_detections):
    trk = tracker()
    for k in range(10):
        pos = [[0.0, 0.0]] + ([[3.0, 3.0]] if k == 4 else [])
        out = trk.step(make_detections(0.1 * k, pos), t=0.1 * k)
        assert len(out) == (1 if k >= 2 else 0)
        if len(out):
            assert out.track_id.tolist() == [1]


def test_ids_are_unique_and_increasing(make_detections):
    trk = tracker(birth_hits=1)
    a = trk.step(make_detections(0.0, [[0.0, 0.0]]), t=0.0)
    b = trk.step(make_detections(0.1, [[0.0, 0.0], [4.0, 0.0]]), t=0.1)
    assert a.track_id.tolist() == [1] and b.track_id.tolist() == [1, 2]
    trk.reset()
    assert trk.step(make_detections(0.0, [[4.0, 0.0]]), t=0.0).track_id.tolist() == [1]


def test_velocity_is_estimated_on_a_straight_walk(make_detections, walk):
    rng = np.random.default_rng(3)
    t = np.arange(0, 3.0 + 1e-9, 0.1)
    truth = walk([-2.0, 1.0], [1.2, -0.3], t)
    trk = tracker()
    for k, tk in enumerate(t):
        out = trk.step(make_detections(tk, truth[k] + rng.normal(0, 0.03, 2)), t=tk)
    np.testing.assert_allclose(out.vel[0], [1.2, -0.3], atol=0.15)
    np.testing.assert_allclose(out.pos[0], truth[-1], atol=0.08)


@pytest.mark.parametrize("model", ["ca", "cv"])
@pytest.mark.parametrize("angle_deg", [60.0, 90.0], ids=["60deg", "90deg"])
def test_identities_survive_a_crossing(crossing_scene, make_detections, angle_deg, model):
    t, truth, noisy = crossing_scene(angle_deg, seed=7)
    trk = tracker(motion_model=model)
    scorer = MotScorer()
    person_of = {}  # track id -> the person it was born on
    for k, tk in enumerate(t):
        out = trk.step(make_detections(tk, noisy[k]), t=tk)
        scorer.add_frame([0, 1], truth[k], out.track_id, out.pos)
        d = np.linalg.norm(out.pos[:, None, :] - truth[k][None, :, :], axis=-1)  # (K, 2)
        for i, tid in enumerate(out.track_id.tolist()):
            person_of.setdefault(tid, int(d[i].argmin()))
            # continuity: every track stays on its own person, through the crossing too
            assert d[i, person_of[tid]] < 0.3, (tk, tid)
        assert len(out) == (2 if k >= 2 else 0)
    s = scorer.summary()
    assert s["id_switches"] == 0
    assert sorted(person_of.items()) == [(1, 0), (2, 1)] or sorted(person_of.items()) == [(1, 1), (2, 0)]
    assert s["mota"] > 0.95 and s["idf1"] > 0.95 and s["motp"] < 0.05


def _occluded_walk(trk, make_detections, walk, *, gap, blind=None):
    """One person along y = 1 at 1.2 m/s for 5 s, undetected for t in ``gap``; the tracks per frame."""
    rng = np.random.default_rng(11)
    t = np.arange(0, 5.0 + 1e-9, 0.1)
    truth = walk([-3.0, 1.0], [1.2, 0.0], t)
    out = []
    for k, tk in enumerate(t):
        hidden = gap[0] - 1e-6 <= tk < gap[1] - 1e-6
        pos = [] if hidden else truth[k] + rng.normal(0, 0.03, 2)
        out.append(trk.step(make_detections(tk, pos), t=tk, blind=blind))
    return t, out


@pytest.mark.parametrize("gap_s", [0.5, 1.0])
def test_coasts_through_an_occlusion_outside_seen_free_space(make_detections, make_blind, walk, gap_s):
    # The person is hidden (no cell seen free): the track coasts and keeps its id.
    blind = make_blind(seen_free=False)
    t, out = _occluded_walk(tracker(), make_detections, walk, gap=(2.0, 2.0 + gap_s), blind=blind)
    ids = {int(i) for o in out for i in o.track_id}
    assert ids == {1}
    assert all(len(o) == 1 for o in out[2:])
    in_gap = [o for tk, o in zip(t, out) if 2.0 - 1e-6 <= tk < 2.0 + gap_s - 1e-6]
    assert all(o.status[0] == TrackStatus.COASTING for o in in_gap)
    assert out[-1].status[0] == TrackStatus.CONFIRMED and out[-1].age_s[0] == 0.0
    assert in_gap[-1].age_s[0] == pytest.approx(gap_s)


def test_track_missing_in_seen_free_space_is_deleted(make_detections, make_blind, walk):
    # Undetected for 1 s where the LiDAR sees free space: deleted once unassigned for more than
    # max_coast_in_view_s = 0.5 s (at t = 2.5 s: last hit 1.9 s); a new id is born after the gap.
    blind = make_blind(seen_free=True)
    t, out = _occluded_walk(tracker(), make_detections, walk, gap=(2.0, 3.0), blind=blind)
    k = {round(tk, 1): i for i, tk in enumerate(t)}
    assert out[k[2.4]].track_id.tolist() == [1]
    assert len(out[k[2.5]]) == 0
    assert len(out[k[3.1]]) == 0  # tentative again
    assert out[k[3.2]].track_id.tolist() == [2]


def test_unassigned_track_is_deleted_after_max_coast(make_detections, walk):
    # Detected until 2.9 s, then never again, no visibility map: kept while age <= 1.5 s.
    t, out = _occluded_walk(tracker(), make_detections, walk, gap=(3.0, 99.0))
    k = {round(tk, 1): i for i, tk in enumerate(t)}
    assert out[k[4.4]].track_id.tolist() == [1] and out[k[4.4]].age_s[0] == pytest.approx(1.5)
    assert len(out[k[4.5]]) == 0 and len(out[-1]) == 0


def test_track_leaving_the_grid_window_is_deleted(make_detections, make_blind):
    # Window x, y in [-2, 2]; detections stop at x = 1.5 (t = 2.5 s), the prediction leaves at
    # x = 2 (t = 2.92 s): deleted at 3.0 s, well before max_coast_s.
    blind = make_blind(seen_free=False, half_m=2.0)
    trk = tracker()
    t = np.arange(0, 3.5 + 1e-9, 0.1)
    x = -1.5 + 1.2 * t
    lens = []
    for tk, xk in zip(t, x):
        pos = [[xk, 0.0]] if tk < 2.5 - 1e-6 else []
        lens.append(len(trk.step(make_detections(tk, pos), t=tk, blind=blind)))
    k = {round(tk, 1): i for i, tk in enumerate(t)}
    assert lens[k[2.9]] == 1 and lens[k[3.0]] == 0


def test_time_must_not_go_backwards(make_detections):
    trk = tracker()
    trk.step(make_detections(1.0, []), t=1.0)
    with pytest.raises(InputError, match="before the previous step"):
        trk.step(make_detections(0.5, []), t=0.5)
    with pytest.raises(InputError, match="finite"):
        trk.step(make_detections(2.0, []), t=float("nan"))
