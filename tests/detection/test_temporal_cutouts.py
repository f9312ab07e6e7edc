"""The temporal channel of the learned detector: the previous scan aligned to the current rays."""
from __future__ import annotations

import numpy as np

from socialfg.detection.cutouts import aligned_ranges, make_cutouts, temporal_cutouts

ANGLES = np.linspace(-np.radians(135), np.radians(135), 768)


def _wall_and_post():
    r = np.full(len(ANGLES), np.inf)
    r[380:390] = 2.0  # a post 2 m ahead
    r[:50] = 5.0
    return r


def test_still_scanner_sees_its_previous_scan():
    r = _wall_and_post()
    out = aligned_ranges(np.zeros(3), ANGLES, r, np.zeros(3), ANGLES)
    np.testing.assert_allclose(out[np.isfinite(r)], r[np.isfinite(r)], atol=1e-9)
    assert np.all(np.isinf(out[~np.isfinite(r)]))


def test_a_scanner_that_stepped_back_sees_the_post_farther():
    r = _wall_and_post()
    pose_now = np.array([-1.0, 0.0, 0.0])  # moved 1 m back along its x axis
    out = aligned_ranges(np.zeros(3), ANGLES, r, pose_now, ANGLES)
    centre = int(np.argmin(np.abs(ANGLES)))
    assert abs(out[centre] - 3.0) < 0.01  # the post, 2 m before, is 3 m away now


def test_a_turned_scanner_sees_the_post_at_another_bearing():
    r = _wall_and_post()
    turn = np.radians(10.0)
    out = aligned_ranges(np.zeros(3), ANGLES, r, np.array([0.0, 0.0, turn]), ANGLES)
    hit = np.flatnonzero(np.isclose(out, 2.0, atol=1e-6))
    shift = np.radians(10.0) / (ANGLES[1] - ANGLES[0])
    assert abs(np.mean(hit) - (384.5 - shift)) < 1.0


def test_still_object_looks_the_same_in_both_channels_a_moving_one_does_not():
    r = _wall_and_post()
    idx, cut = temporal_cutouts(ANGLES, r, r, window_m=1.0, n_points=48, depth_m=1.0)
    i0, one = make_cutouts(ANGLES, r, window_m=1.0, n_points=48, depth_m=1.0)
    np.testing.assert_array_equal(idx, i0)
    assert cut.shape == (len(idx), 2, 48)
    np.testing.assert_array_equal(cut[:, 0], one)
    np.testing.assert_array_equal(cut[:, 1], cut[:, 0])
    moved = np.full(len(ANGLES), np.inf)
    moved[395:405] = 2.0  # the post was elsewhere before
    moved[:50] = 5.0
    _, cut2 = temporal_cutouts(ANGLES, r, moved, window_m=1.0, n_points=48, depth_m=1.0)
    post = np.isin(idx, np.arange(380, 390))
    assert np.abs(cut2[post, 1] - cut2[post, 0]).max() > 0.5
    np.testing.assert_array_equal(cut2[~post & (idx < 50), 1], cut2[~post & (idx < 50), 0])
