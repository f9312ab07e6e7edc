"""Real annotated scans (leg_tracker bags): reading, scoring with known answers, training labels."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from socialfg.config import load_config
from socialfg.detection.real_training import IGNORE_NEAR_PERSON_M, LEG_POINT_RADIUS_M, mirrored, real_scan_points
from socialfg.evaluation.real_scans import (TRAIN_BAGS, VALIDATION_BAGS, AnnotatedScans, read_annotated_bag,
                                            real_bag_paths, score_positions)
from socialfg.io.bags import read_bag

BAGS = Path(__file__).resolve().parents[2] / "data" / "real-scans" / "leg_tracker"


@pytest.fixture(scope="module")
def p3() -> AnnotatedScans:
    return read_annotated_bag(BAGS / "positive_3_extracted.bag")


def test_split_is_disjoint_and_every_bag_is_there():
    bags = real_bag_paths(BAGS)
    assert set(TRAIN_BAGS) | set(VALIDATION_BAGS) == set(bags)
    assert not set(TRAIN_BAGS) & set(VALIDATION_BAGS)


def test_annotated_bag_pairs_legs_with_scans(p3):
    assert len(p3) == 175 and p3.sector_deg == (-15.0, 15.0)
    assert all(1 <= len(lg) <= 4 for lg in p3.legs)
    np.testing.assert_allclose(p3.person[1], np.mean(p3.legs[1], axis=0))
    # the first annotation of the bag (read by hand): three clusters, its scan follows it
    np.testing.assert_allclose(p3.legs[0][0], [0.68348, -0.17088], atol=1e-4)
    # every annotated scan is a scan of the full recording (same header stamp)
    full = read_bag(BAGS / "positive_3.bag", scan_topic="right_scan")
    stamps = set(np.round(np.array([s.t for s in full.scans]) * 1e9).astype(np.int64).tolist())
    assert set(p3.stamp_ns.tolist()) <= stamps


def test_score_positions_known_answers(p3):
    sub = AnnotatedScans("x", p3.scans[:3], p3.stamp_ns[:3], p3.legs[:3],
                         np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]), (-15.0, 15.0))
    pos = [np.array([[1.2, 0.0], [1.3, 0.1], [0.0, 4.0]]),  # found; one other in the sector, one outside
           np.array([[2.6, 0.0]]),                          # 0.6 m away: missed, one other (in sector)
           np.zeros((0, 2))]                                # nothing
    s = score_positions(sub, pos)
    assert s.scans == 3 and s.recall == pytest.approx(1 / 3)
    assert s.other_per_scan == pytest.approx(3 / 3) and s.other_in_sector_per_scan == pytest.approx(2 / 3)


def test_real_training_labels_follow_the_annotation_rule(p3):
    cfg = load_config().detection
    one = AnnotatedScans(p3.name, p3.scans[:5], p3.stamp_ns[:5], p3.legs[:5], p3.person[:5], p3.sector_deg)
    cut, label, offset, scan_index = real_scan_points(one, cfg)
    assert len(cut) == len(label) == len(offset) == len(scan_index) > 1000
    assert 0 < label.sum() < 0.2 * len(label)  # a few leg points, a room of background
    assert np.all(offset[~label] == 0)
    # the offset of a person point points at the mean of the legs, within the leg radius + spread
    assert np.all(np.hypot(offset[label, 0], offset[label, 1]) < LEG_POINT_RADIUS_M + 1.0)
    assert IGNORE_NEAR_PERSON_M > LEG_POINT_RADIUS_M
    mc, mo = mirrored(cut, offset)
    np.testing.assert_array_equal(mc[:, 0], cut[:, -1])
    np.testing.assert_array_equal(mo[:, 1], -offset[:, 1])
