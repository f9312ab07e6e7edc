"""Property tests of the smoother's first stage (hypothesis): tracklets of random walkers with
noise, missed detections and legs detected twice, with and without the merge of duplicates
(``offline.merge_radius_m``, :func:`socialfg.pipeline.smoother_tracklets.merge_duplicates`).

Why each should hold: every detection of a scan either joins a live tracklet or starts one, and a
merge only moves a tracklet's detections into another's, averaging two of one scan; so (1) a
tracklet holds at most one position per scan, (2) a scan with detections is covered by at least one
tracklet and by no more tracklets than it has detections, and (3) each tracklet position lies in
the bounding box of that scan's detections (a mean of some of them).
"""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from socialfg.pipeline.smoother_tracklets import build_tracklets

DT = 0.133
KW = dict(qc=0.02, sigma_z=0.2, init_vel_std=1.0, gate_chi2=9.21, max_miss_s=2.0)


def _recording(seed: int, people: int, n: int, double_p: float, miss_p: float):
    rng = np.random.default_rng(seed)
    times = np.arange(n) * DT
    start = rng.uniform(-4, 4, (people, 2))
    vel = rng.uniform(-1.5, 1.5, (people, 2))
    dets = []
    for t in times:
        rows = []
        for p0, v in zip(start, vel):
            c = p0 + v * t + rng.normal(0, 0.03, 2)
            if rng.random() < miss_p:
                continue
            if rng.random() < double_p:  # both legs, 0.3 m apart across the walking direction
                side = np.array([-v[1], v[0]]) / max(np.hypot(*v), 1e-9)
                rows += [c + 0.15 * side, c - 0.15 * side]
            else:
                rows.append(c)
        dets.append(np.array(rows, dtype=np.float64).reshape(-1, 2))
    return times, dets


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), people=st.integers(1, 6), n=st.integers(2, 40),
       double_p=st.floats(0, 0.6), miss_p=st.floats(0, 0.4), radius=st.sampled_from([0.0, 0.2, 0.35]))
def test_tracklets_cover_every_detected_scan_once_per_tracklet(seed, people, n, double_p, miss_p, radius):
    times, dets = _recording(seed, people, n, double_p, miss_p)
    out = build_tracklets(times, dets, merge_radius_m=radius, **KW)
    per_step = np.zeros(n, np.int64)
    for tr in out:
        assert len(tr.steps) and np.all(np.diff(tr.steps) > 0)  # (1)
        per_step[tr.steps] += 1
        for k, z in zip(tr.steps.tolist(), tr.z):  # (3)
            lo, hi = dets[k].min(axis=0), dets[k].max(axis=0)
            assert np.all(z >= lo - 1e-12) and np.all(z <= hi + 1e-12)
    counts = np.array([len(d) for d in dets])
    assert np.all((per_step >= 1) == (counts >= 1)) and np.all(per_step <= counts)  # (2)
