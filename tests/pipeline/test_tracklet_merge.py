"""offline.merge_radius_m: two live tracklets on one person (its two legs, then one detection they
take in turn) are merged into one; two people walking side by side are not."""
from __future__ import annotations

import numpy as np

from socialfg.pipeline.smoother_tracklets import build_tracklets

DT = 0.133  # s, a 7.5 Hz scanner
KW = dict(qc=0.02, sigma_z=0.2, init_vel_std=1.0, gate_chi2=9.21, max_miss_s=2.0)


def _one_person_two_legs(n: int = 40, legs_until: int = 8) -> tuple[np.ndarray, list[np.ndarray]]:
    """A person walking 1 m/s along x; for the first scans both legs are detected 0.3 m apart
    (the learned detector's NMS radius), then one detection of the person, alternating between
    the legs' sides by +-0.05 m."""
    times = np.arange(n) * DT
    centre = np.column_stack([times * 1.0, np.zeros(n)])
    dets = []
    for k in range(n):
        if k < legs_until:
            dets.append(centre[k] + np.array([[0.0, 0.15], [0.0, -0.15]]))
        else:
            dets.append(centre[k:k + 1] + np.array([[0.0, 0.05 if k % 2 else -0.05]]))
    return times, dets


def test_a_second_tracklet_on_the_same_person_is_merged_into_the_first():
    times, dets = _one_person_two_legs()
    apart = build_tracklets(times, dets, **KW)
    # the defect: two tracklets on one person to the end, taking its detection in turn
    assert len(apart) == 2 and all(t.steps[-1] >= len(times) - 2 for t in apart)
    assert not set(apart[0].steps[8:].tolist()) & set(apart[1].steps[8:].tolist())
    merged = build_tracklets(times, dets, merge_radius_m=0.35, **KW)
    assert len(merged) == 1
    tr = merged[0]
    np.testing.assert_array_equal(tr.steps, np.arange(len(times)))  # every scan, one position each
    # where both legs were detected, the person is their mean (on the walking line y = 0)
    np.testing.assert_allclose(tr.z[:8, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.z[:, 0], times * 1.0, atol=1e-12)


def test_two_people_side_by_side_stay_two_tracklets():
    n = 40
    times = np.arange(n) * DT
    a = np.column_stack([times * 1.2, np.zeros(n)])
    b = a + np.array([0.0, 0.6])  # shoulder to shoulder: the centres 0.6 m apart
    dets = [np.vstack([a[k], b[k]]) for k in range(n)]
    out = build_tracklets(times, dets, merge_radius_m=0.35, **KW)
    assert len(out) == 2 and all(len(t.steps) == n for t in out)
    assert build_tracklets(times, dets, **KW)[0].steps.tolist() == out[0].steps.tolist()
