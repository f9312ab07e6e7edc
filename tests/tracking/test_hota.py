"""HOTA / DetA / AssA of MotScorer(hota=True) on hand cases with known answers.

TrackEval evaluates 19 thresholds alpha = 0.05, 0.10, ..., 0.95; a pair matches at alpha when its
similarity 1 - d / 0.5 m is >= alpha, and each score is the mean over the thresholds.
"""
import numpy as np
import pytest

from socialfg.tracking import MotScorer

A = np.array([[0.0, 0.0], [3.0, 0.0]])
EMPTY = np.zeros((0, 2))
N_ALPHA = 19


def scored(frames, **kw):
    sc = MotScorer(hota=True, **kw)
    for gt_ids, gt_pos, hyp_ids, hyp_pos in frames:
        sc.add_frame(gt_ids, gt_pos, hyp_ids, hyp_pos)
    return sc.summary()


def walking(k):
    """Two people 3 m apart walking along x, 0.1 m per frame."""
    return A + [0.1 * k, 0.0]


def test_perfect_tracks_give_one():
    s = scored([([7, 8], walking(k), [1, 2], walking(k)) for k in range(10)])
    assert s["hota"] == pytest.approx(1.0) and s["deta"] == pytest.approx(1.0)
    assert s["assa"] == pytest.approx(1.0)
    assert s["mota"] == 1.0 and s["idf1"] == 1.0  # the motmetrics keys are still there
    assert all(type(s[k]) is float for k in ("hota", "deta", "assa"))


def test_quarter_metre_offset_matches_at_ten_of_nineteen_thresholds():
    # d = 0.25 m exactly (offset along y only, so no rounding): similarity 1 - 0.25/0.5 = 0.5.
    # Matched for alpha in {0.05, ..., 0.50} (10 thresholds): DetA = AssA = HOTA = 1 there;
    # unmatched for {0.55, ..., 0.95} (9): all 0. Mean over 19: 10/19 = 0.526316 for all three.
    s = scored([([7, 8], walking(k), [1, 2], walking(k) + [0.0, 0.25]) for k in range(10)])
    assert s["hota"] == pytest.approx(10 / N_ALPHA)
    assert s["deta"] == pytest.approx(10 / N_ALPHA)
    assert s["assa"] == pytest.approx(10 / N_ALPHA)
    assert s["mota"] == 1.0  # CLEAR-MOT matches anything within 0.5 m


def test_one_identity_switch_halfway():
    # Person 7 is track 1 for 5 frames, then track 3 for 5. Every detection matches: DetA = 1.
    # Each (7, track) pair: TPA 5, FNA 5, FPA 0 -> A = 5 / 10; AssA = (5 * 0.5 + 5 * 0.5) / 10
    # = 0.5; HOTA = sqrt(1 * 0.5) = 0.7071 (IDF1 = 0.5, MOTA = 0.9 for comparison).
    s = scored([([7], A[:1], [1 if k < 5 else 3], A[:1]) for k in range(10)])
    assert s["deta"] == pytest.approx(1.0)
    assert s["assa"] == pytest.approx(0.5)
    assert s["hota"] == pytest.approx(np.sqrt(0.5))
    assert s["idf1"] == pytest.approx(0.5) and s["mota"] == pytest.approx(0.9)


def test_ids_swapped_between_two_people_halfway():
    # Tracks 1, 2 follow people 7, 8 for 5 frames, then swap. Every person-track pair has
    # TPA 5 over 10 gt and 10 track detections: A = 5 / (10 + 10 - 5) = 1/3; AssA = 1/3,
    # DetA = 1, HOTA = sqrt(1/3) = 0.5774.
    frames = [([7, 8], walking(k), [1, 2] if k < 5 else [2, 1], walking(k)) for k in range(10)]
    s = scored(frames)
    assert s["deta"] == pytest.approx(1.0)
    assert s["assa"] == pytest.approx(1 / 3)
    assert s["hota"] == pytest.approx(np.sqrt(1 / 3))
    assert s["id_switches"] == 2


def test_ids_swapped_for_the_whole_sequence_is_just_a_relabelling():
    s = scored([([7, 8], walking(k), [2, 1], walking(k)) for k in range(10)])
    assert s["hota"] == pytest.approx(1.0)


def test_one_person_never_tracked():
    # TP 10, FN 10, FP 0: DetA = 10 / 20 = 0.5; the tracked pair is perfect: AssA = 1;
    # HOTA = sqrt(0.5).
    s = scored([([7, 8], walking(k), [1], walking(k)[:1]) for k in range(10)])
    assert s["deta"] == pytest.approx(0.5)
    assert s["assa"] == pytest.approx(1.0)
    assert s["hota"] == pytest.approx(np.sqrt(0.5))


def test_similarity_vanishes_at_the_match_radius():
    # 0.5 m: similarity 0, never matched. 0.49 m: similarity 0.02 < 0.05, the loosest threshold,
    # so HOTA still matches nothing while CLEAR-MOT (d <= 0.5 m) does.
    for d, mota in ((0.5, 1.0), (0.49, 1.0), (0.6, -1.0)):
        s = scored([([7], [[0.0, 0.0]], [1], [[d, 0.0]])])
        assert s["hota"] == 0.0 and s["deta"] == 0.0, d
        assert s["mota"] == pytest.approx(mota), d
    s = scored([([7], [[0.0, 0.0]], [1], [[0.25, 0.0]])], max_dist_m=1.0)  # similarity 0.75
    assert s["hota"] == pytest.approx(15 / N_ALPHA)  # alpha 0.05 .. 0.75


def test_no_hypotheses_give_zero():
    s = scored([([7, 8], walking(k), [], EMPTY) for k in range(5)])
    assert s["hota"] == 0.0 and s["deta"] == 0.0 and s["assa"] == 0.0


def test_empty_scorer_and_empty_frames():
    s = MotScorer(hota=True).summary()
    assert s == {"mota": 0.0, "motp": 0.0, "idf1": 0.0, "id_switches": 0,
                 "hota": 0.0, "deta": 0.0, "assa": 0.0}
    s = scored([([], EMPTY, [], EMPTY)] * 3)  # frames, but nobody anywhere
    assert s["hota"] == 0.0 and not any(np.isnan(v) for v in s.values())
    s = scored([([], EMPTY, [1], [[0.0, 0.0]])])  # a false positive only
    assert s["hota"] == 0.0
    # Frames with nobody, or with only a miss, mixed into a perfect track.
    frames = [([], EMPTY, [], EMPTY), ([7], A[:1], [], EMPTY), ([7], A[:1], [1], A[:1]),
              ([7], A[:1], [1], A[:1]), ([], EMPTY, [], EMPTY)]
    s = scored(frames)
    # DetA = TP 2 / (TP 2 + FN 1) = 2/3. The one pair (7, 1): TPA 2, FNA = 3 - 2 (the missed
    # frame counts against the association too), FPA 0: A = 2 / 3 = AssA. HOTA = sqrt(2/3 * 2/3).
    assert s["deta"] == pytest.approx(2 / 3)
    assert s["assa"] == pytest.approx(2 / 3)
    assert s["hota"] == pytest.approx(2 / 3)


def test_default_scorer_keeps_its_keys():
    sc = MotScorer()
    sc.add_frame([7], A[:1], [1], A[:1])
    assert set(sc.summary()) == {"mota", "motp", "idf1", "id_switches"}


def test_scoring_prints_nothing(capfd):
    s = scored([([7, 8], walking(k), [1, 2] if k < 5 else [2, 1], walking(k)) for k in range(6)])
    assert s["hota"] > 0.0
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_ids_need_not_be_contiguous_or_small():
    big = [10**12, -5]
    s = scored([(big, walking(k), [999, 3], walking(k)) for k in range(4)])
    assert s["hota"] == pytest.approx(1.0)
