"""Motion confirmation in Vanilla-MOT: a still track stays tentative until it walks; 0 = the plain tracker."""
import dataclasses

import numpy as np
import pytest

from socialfg.config import TrackingConfig
from socialfg.tracking import VanillaMOT

MOTION = TrackingConfig(confirm_motion_m=0.5)


def tracker(**changes) -> VanillaMOT:
    return VanillaMOT(dataclasses.replace(MOTION, **changes))


def test_a_still_track_stays_tentative_until_it_walks(make_detections):
    trk = tracker()
    for k in range(40):  # 4 s standing at (1, 2): far beyond the birth window
        assert len(trk.step(make_detections(0.1 * k, [[1.0, 2.0]]), t=0.1 * k)) == 0
        assert trk.n_tentative == 1  # kept: it has its hits and keeps being matched
    confirmed_at = None
    for k in range(40, 80):  # then walks along x at 1 m/s
        x = 1.0 + 0.1 * (k - 39)
        out = trk.step(make_detections(0.1 * k, [[x, 2.0]]), t=0.1 * k)
        if len(out) and confirmed_at is None:
            confirmed_at = k
            assert out.track_id.tolist() == [1]
            assert x - 1.0 >= MOTION.confirm_motion_m  # the filter lags the detections
            assert out.hits.tolist() == [k + 1]  # the same track: every standing hit counts
    assert confirmed_at is not None and confirmed_at - 40 < 15  # within 1.5 s of walking
    # without motion confirmation the same person is confirmed at the second hit
    plain = tracker(confirm_motion_m=0.0)
    assert [len(plain.step(make_detections(0.1 * k, [[1.0, 2.0]]), t=0.1 * k)) for k in range(3)] == [0, 1, 1]


def test_a_walker_is_confirmed_once_it_moved(make_detections, walk):
    t = np.arange(0, 2.0, 0.1)
    path = walk([0.0, 0.0], [1.2, 0.0], t)
    trk = tracker()
    first = next(k for k, (tk, p) in enumerate(zip(t, path)) if len(trk.step(make_detections(tk, [p]), t=tk)))
    assert 0.5 <= path[first, 0] <= 1.2  # moved 0.5 m (filtered) after 0.42 s of walking; not much later


def test_an_unmatched_still_track_is_deleted_by_the_coasting_rules(make_detections, make_blind):
    trk = tracker()
    for k in range(20):
        trk.step(make_detections(0.1 * k, [[1.0, 2.0]]), t=0.1 * k)
    assert trk.n_tentative == 1
    alive = []
    for k in range(20, 40):  # no more detections: coasts for max_coast_s, then goes
        trk.step(make_detections(0.1 * k, np.zeros((0, 2))), t=0.1 * k)
        alive.append(trk.n_tentative)
    last_hit_t, gone_t = 1.9, 0.1 * (20 + alive.index(0))
    assert gone_t - last_hit_t == pytest.approx(MOTION.max_coast_s + 0.1)
    # in view (the LiDAR sees free space where it should be), it goes after max_coast_in_view_s
    trk = tracker()
    for k in range(20):
        trk.step(make_detections(0.1 * k, [[1.0, 2.0]]), t=0.1 * k)
    blind = make_blind(seen_free=True)
    gone = next(k for k in range(20, 40)
                if not trk.step(make_detections(0.1 * k, np.zeros((0, 2))), t=0.1 * k, blind=blind) and not trk.n_tentative)
    assert 0.1 * gone - 1.9 == pytest.approx(MOTION.max_coast_in_view_s + 0.1)


def test_the_hits_window_still_deletes_sparse_tracks(make_detections):
    trk = tracker(birth_hits=3)
    for k in range(7):  # hits at frames 0 and 3 only: 2 of 3 hits in the window of 5
        trk.step(make_detections(0.1 * k, [[1.0, 2.0]] if k in (0, 3) else []), t=0.1 * k)
        if k == 4:
            assert trk.n_tentative == 0


def _sequence(seed: int, frames: int = 80):
    """Five people (one standing still) with misses and clutter, 10 Hz, seeded."""
    rng = np.random.default_rng(seed)
    start, vel = rng.uniform(-4, 4, (5, 2)), rng.normal(0, 0.8, (5, 2))
    vel[0] = 0.0
    out = []
    for k in range(frames):
        t = 0.1 * k
        pos = start + vel * t + rng.normal(0, 0.05, (5, 2))
        pos = pos[rng.random(5) > 0.15]
        out.append((t, np.concatenate([pos, rng.uniform(-6, 6, (rng.poisson(1.0), 2))])))
    return out


#: Digests of the tracker before motion confirmation existed (same sequence, seed 0): rows
#: published, sum of ids, sum of id * frame, sum of hits, sum of |pos| + |vel| + |cov| + age + status.
BEFORE = {
    "default": (468, 2701, 135794, 10349, 4454.778205285707),
    "cv3": (357, 1408, 62600, 10091, 2955.635706949762),
    "hits1": (1108, 22691, 1238893, 11272, 13563.430408765564),
}
CONFIGS = {"default": {}, "cv3": dict(birth_hits=3, motion_model="cv"), "hits1": dict(birth_hits=1)}


@pytest.mark.parametrize("name", list(BEFORE), ids=list(BEFORE))
def test_zero_motion_is_the_tracker_of_before(name, make_detections, make_blind):
    trk = VanillaMOT(TrackingConfig(confirm_motion_m=0.0, **CONFIGS[name]))
    blind = make_blind(seen_free=True, half_m=6.0)
    rows = ids = idk = hits = 0
    fsum = 0.0
    for k, (t, z) in enumerate(_sequence(0)):
        tr = trk.step(make_detections(t, z), t=t, blind=blind if k % 2 else None)
        rows, ids, idk, hits = rows + len(tr), ids + int(tr.track_id.sum()), idk + int((tr.track_id * k).sum()), \
            hits + int(tr.hits.sum())
        fsum += float(np.abs(tr.pos).sum() + np.abs(tr.vel).sum() + np.abs(tr.cov).sum() + tr.age_s.sum()
                      + tr.status.sum())
    assert (rows, ids, idk, hits) == BEFORE[name][:4]
    assert fsum == pytest.approx(BEFORE[name][4], rel=1e-12)  # bit-identical here; slack for other BLAS builds


def test_motion_confirmation_drops_the_still_person_only(make_detections):
    seq = _sequence(1)
    plain, moving = VanillaMOT(TrackingConfig()), tracker()
    for t, z in seq:
        a = plain.step(make_detections(t, z), t=t)
        b = moving.step(make_detections(t, z), t=t)
    # the still person (index 0 of the truth) is published by the plain tracker only
    start = np.random.default_rng(1).uniform(-4, 4, (5, 2))
    assert np.min(np.linalg.norm(a.pos - start[0], axis=1)) < 0.3
    assert len(b) == 0 or np.min(np.linalg.norm(b.pos - start[0], axis=1)) > 0.3
    assert len(b) >= 3  # the walkers (some may have left the clutter-free area or be missed)
