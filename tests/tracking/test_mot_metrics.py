"""MotScorer on hand cases with known MOTA / MOTP / IDF1 / switches."""
import numpy as np
import pytest

from socialfg.errors import ShapeError
from socialfg.tracking import MotScorer

A = np.array([[0.0, 0.0], [3.0, 0.0]])


def test_perfect_tracks():
    sc = MotScorer()
    for k in range(10):
        sc.add_frame([7, 8], A + [0.1 * k, 0], [1, 2], A + [0.1 * k, 0])
    s = sc.summary()
    assert s == {"mota": 1.0, "motp": 0.0, "idf1": 1.0, "id_switches": 0}
    assert all(type(v) in (float, int) for v in s.values())
    assert type(s["id_switches"]) is int and type(s["mota"]) is float


def test_motp_is_in_metres():
    sc = MotScorer()
    for _ in range(4):
        sc.add_frame([7, 8], A, [1, 2], A + [[0.1, 0.0], [0.0, 0.3]])
    assert sc.summary()["motp"] == pytest.approx(0.2)  # mean of 0.1 m and 0.3 m, not squared


def test_one_identity_switch():
    # Person 7 is track 1 for 5 frames, then track 3: one switch.
    #   MOTA = 1 - 1 / 10;  IDF1 = 2 * 5 / (2 * 5 + 5 + 5) = 0.5
    sc = MotScorer()
    for k in range(10):
        sc.add_frame([7], A[:1], [1 if k < 5 else 3], A[:1])
    s = sc.summary()
    assert s["id_switches"] == 1
    assert s["mota"] == pytest.approx(0.9)
    assert s["idf1"] == pytest.approx(0.5)


def test_beyond_half_a_metre_is_a_miss_and_a_false_positive():
    sc = MotScorer()
    sc.add_frame([7], [[0.0, 0.0]], [1], [[0.6, 0.0]])
    s = sc.summary()
    assert s["mota"] == pytest.approx(-1.0)  # 1 - (1 FN + 1 FP) / 1 GT
    assert s["motp"] == 0.0  # no match: undefined, reported as 0
    sc = MotScorer()
    sc.add_frame([7], [[0.0, 0.0]], [1], [[0.49, 0.0]])
    assert sc.summary()["motp"] == pytest.approx(0.49)


def test_empty_frames_and_undefined_scores():
    assert MotScorer().summary() == {"mota": 0.0, "motp": 0.0, "idf1": 0.0, "id_switches": 0}
    sc = MotScorer()
    sc.add_frame([], np.zeros((0, 2)), [], np.zeros((0, 2)))
    sc.add_frame([], np.zeros((0, 2)), [1], [[0.0, 0.0]])  # a false positive, no ground truth
    s = sc.summary()
    assert s["mota"] == 0.0 and s["motp"] == 0.0 and s["idf1"] == 0.0
    assert not any(np.isnan(v) for v in s.values())
    sc = MotScorer()
    sc.add_frame([7], [[0.0, 0.0]], [], np.zeros((0, 2)))  # a miss
    sc.add_frame([7], [[0.0, 0.0]], [1], [[0.0, 0.0]])
    sc.add_frame([], np.zeros((0, 2)), [], np.zeros((0, 2)))
    s = sc.summary()
    assert s["mota"] == pytest.approx(0.5) and sc.n_frames == 3


def test_bad_frames_raise():
    with pytest.raises(ShapeError, match="gt has 2 ids but 1 positions"):
        MotScorer().add_frame([1, 2], [[0.0, 0.0]], [], np.zeros((0, 2)))
    with pytest.raises(ShapeError, match="not unique"):
        MotScorer().add_frame([1, 1], A, [], np.zeros((0, 2)))
