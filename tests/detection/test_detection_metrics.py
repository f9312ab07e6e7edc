"""Tests for socialfg.detection.metrics: known answers for matching, AP and peak F1."""
import numpy as np
import pytest

from socialfg.detection.metrics import (
    average_precision,
    detection_scores,
    match_frame,
    peak_f1,
    precision_recall,
)
from socialfg.errors import InputError, ShapeError

GT = np.array([[0.0, 0.0], [2.0, 0.0]])


def test_match_frame_one_to_one_and_radius():
    det = np.array([[0.1, 0.0], [0.2, 0.0], [2.4, 0.0], [9.0, 9.0]])
    # Both near detections want gt 0; only one gets it; gt 1 is 0.4 m from det 2.
    np.testing.assert_array_equal(match_frame(det, GT, radius_m=0.5), [True, False, True, False])
    np.testing.assert_array_equal(match_frame(det, GT, radius_m=0.3), [True, False, False, False])


def test_match_frame_prefers_more_matches_over_shorter_distance():
    # det 0 sits right on gt 0 but is the only detection that can reach gt 1; greedy nearest would
    # give one match, Hungarian (maximum size first) gives two.
    gt = np.array([[0.0, 0.0], [0.45, 0.0]])
    det = np.array([[0.05, 0.0], [-0.3, 0.0]])
    np.testing.assert_array_equal(match_frame(det, gt, radius_m=0.45), [True, True])


def test_match_frame_empty():
    assert match_frame(np.zeros((0, 2)), GT, radius_m=0.5).shape == (0,)
    np.testing.assert_array_equal(match_frame(GT, np.zeros((0, 2)), radius_m=0.5), [False, False])


def test_perfect_detections_ap_one():
    frames = [(GT + 0.05, np.array([0.9, 0.8]), GT), (GT[:1], np.array([0.7]), GT[:1])]
    assert average_precision(frames, radius_m=0.3) == pytest.approx(1.0)
    f1, thr = peak_f1(frames, radius_m=0.3)
    assert f1 == pytest.approx(1.0) and thr == pytest.approx(0.7)


def test_half_missed_recall_plateau_and_ap_half():
    frames = [(GT[:1], np.array([0.9]), GT), (GT[1:], np.array([0.6]), GT)]
    precision, recall, thresholds = precision_recall(frames, radius_m=0.5)
    np.testing.assert_allclose(precision, [1.0, 1.0])
    np.testing.assert_allclose(recall, [0.25, 0.5])
    np.testing.assert_allclose(thresholds, [0.9, 0.6])
    frames = [(GT[:1], np.array([0.9]), GT), (GT[:1], np.array([0.6]), GT)]
    assert average_precision(frames, radius_m=0.5) == pytest.approx(0.5)


def test_false_positive_with_top_score_by_hand():
    # Scores 0.9 (false), 0.8 (true), 0.7 (true), 0.6 (false); 2 people.
    # (P, R): (0, 0), (1/2, 1/2), (2/3, 1), (1/2, 1). Envelope at R = 1/2 is max(1/2, 2/3, 1/2) = 2/3,
    # so AP = 1/2 * 2/3 + 1/2 * 2/3 = 2/3. F1: 0, 1/2, 4/5, 2/3 -> peak 0.8 at threshold 0.7.
    det = np.array([[5.0, 5.0], [0.0, 0.1], [2.0, 0.1], [7.0, 0.0]])
    frames = [(det, np.array([0.9, 0.8, 0.7, 0.6]), GT)]
    precision, recall, _ = precision_recall(frames, radius_m=0.5)
    np.testing.assert_allclose(precision, [0.0, 0.5, 2 / 3, 0.5])
    np.testing.assert_allclose(recall, [0.0, 0.5, 1.0, 1.0])
    assert average_precision(frames, radius_m=0.5) == pytest.approx(2 / 3)
    f1, thr = peak_f1(frames, radius_m=0.5)
    assert f1 == pytest.approx(0.8) and thr == pytest.approx(0.7)


def test_radius_respected():
    frames = [(GT + [0.0, 0.4], np.array([0.9, 0.8]), GT)]
    assert average_precision(frames, radius_m=0.5) == pytest.approx(1.0)
    assert average_precision(frames, radius_m=0.3) == pytest.approx(0.0)


def test_matching_is_exact_per_threshold():
    # One person, detections 0.1 m (score 0.5) and 0.4 m (score 0.9) away. At threshold 0.9 the
    # far one matches (TP); at 0.5 still one match. Curve: (1, 1) then (1/2, 1); AP = 1. A single
    # matching over all detections would credit the near, low-score one and report AP = 1/2.
    frames = [(np.array([[0.4, 0.0], [0.1, 0.0]]), np.array([0.9, 0.5]), GT[:1])]
    precision, recall, _ = precision_recall(frames, radius_m=0.5)
    np.testing.assert_allclose(precision, [1.0, 0.5])
    np.testing.assert_allclose(recall, [1.0, 1.0])
    assert average_precision(frames, radius_m=0.5) == pytest.approx(1.0)


def test_tied_scores_share_one_point():
    det = np.array([[0.0, 0.0], [5.0, 5.0]])
    precision, recall, thresholds = precision_recall([(det, np.array([0.5, 0.5]), GT)], radius_m=0.5)
    np.testing.assert_allclose(precision, [0.5])
    np.testing.assert_allclose(recall, [0.5])
    np.testing.assert_allclose(thresholds, [0.5])


def test_no_detections_and_no_people():
    frames = [(np.zeros((0, 2)), np.zeros(0), GT)]
    assert average_precision(frames, radius_m=0.5) == 0.0
    assert peak_f1(frames, radius_m=0.5) == (0.0, 1.0)
    with pytest.raises(InputError, match="no ground-truth"):
        average_precision([(GT, np.array([0.9, 0.8]), np.zeros((0, 2)))], radius_m=0.5)


def test_bad_shapes():
    with pytest.raises(ShapeError, match="frame 0"):
        precision_recall([(GT, np.array([0.9]), GT)], radius_m=0.5)
    with pytest.raises(ShapeError, match="det_pos"):
        match_frame(np.zeros((3, 3)), GT, radius_m=0.5)


def test_detection_scores_keys():
    det = np.array([[0.0, 0.4], [2.0, 0.0]])  # first: TP at 0.5 m only
    scores = detection_scores([(det, np.array([0.9, 0.8]), GT)])
    assert set(scores) == {"ap_0.3", "ap_0.5", "peak_f1"}
    assert scores["ap_0.5"] == pytest.approx(1.0)
    assert scores["ap_0.3"] == pytest.approx(0.25)  # (P, R) = (0, 0), (1/2, 1/2): 1/2 * 1/2
    assert scores["peak_f1"] == pytest.approx(1.0)
