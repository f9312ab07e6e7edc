"""DR-SPAAM cutouts on hand-made scans (known answers)."""
import numpy as np
import pytest

from socialfg.detection.cutouts import (
    cutout_half_angle,
    from_polar_frame,
    make_cutouts,
    point_xy,
    to_polar_frame,
)

N_RAYS = 720
ANGLES = -np.pi + np.arange(N_RAYS) * (2 * np.pi / N_RAYS)
STEP = 2 * np.pi / N_RAYS


def cut(ranges, angles=ANGLES, *, window_m=1.0, n_points=48, depth_m=1.0):
    return make_cutouts(angles, ranges, window_m=window_m, n_points=n_points, depth_m=depth_m)


def test_constant_range_gives_zero_cutouts():
    idx, c = cut(np.full(N_RAYS, 3.0))
    assert c.shape == (N_RAYS, 48) and c.dtype == np.float32 and idx.dtype == np.int64
    np.testing.assert_array_equal(idx, np.arange(N_RAYS))
    np.testing.assert_array_equal(c, 0.0)


def test_step_edge_known_values():
    ranges = np.where(np.arange(N_RAYS) < 360, 3.0, 3.4)
    idx, c = cut(ranges)
    left, right = c[359], c[360]  # the last near point, the first far point
    # Samples 0..23 lie at or left of the point's own ray; sample 24 rounds to the ray itself
    # (offset 18.9 rays * 1/47 < 0.5); from sample 25 on the window reaches the far side.
    np.testing.assert_allclose(left[:25], 0.0)
    np.testing.assert_allclose(left[25:], 0.4, atol=1e-6)
    np.testing.assert_allclose(right[23:], 0.0)
    np.testing.assert_allclose(right[:23], -0.4, atol=1e-6)


def test_depth_clipping_and_normalisation():
    ranges = np.where(np.arange(N_RAYS) < 360, 2.0, 6.0)
    _, c = cut(ranges, depth_m=0.5)
    assert c.min() == -1.0 and c.max() == 1.0
    np.testing.assert_allclose(c[359, -1], 1.0)
    np.testing.assert_allclose(c[360, 0], -1.0)


def test_no_return_rays_are_skipped_and_count_as_far():
    ranges = np.full(N_RAYS, np.inf)
    ranges[100:110] = 4.0
    idx, c = cut(ranges, depth_m=1.0)
    np.testing.assert_array_equal(idx, np.arange(100, 110))
    # 1 m at 4 m spans 2 atan(1/8) = 28.6 rays: both ends of every cutout are beyond the band.
    np.testing.assert_allclose(c[:, 0], 1.0)
    np.testing.assert_allclose(c[:, -1], 1.0)
    assert np.all((c == 0.0) | (c == 1.0))


def test_empty_scan():
    idx, c = cut(np.full(N_RAYS, np.inf))
    assert idx.shape == (0,) and c.shape == (0, 48)


@pytest.mark.parametrize("r", [0.5, 1.0, 2.0, 4.0, 7.5], ids=lambda r: f"{r}m")
def test_window_width_shrinks_with_range(r):
    """The window reaches rint(atan(w / 2r) / dtheta) rays either side of the point."""
    half_rays = int(np.rint(np.arctan(0.5 / r) / STEP))
    assert np.isclose(cutout_half_angle(np.array([r]), window_m=1.0)[0], np.arctan(0.5 / r))
    i = 360
    for band, inside in ((half_rays, True), (half_rays - 1, False)):
        ranges = np.full(N_RAYS, np.inf)
        ranges[i - band:i + band + 1] = r
        idx, c = cut(ranges)
        row = c[np.flatnonzero(idx == i)[0]]
        if inside:
            np.testing.assert_array_equal(row, 0.0)
        else:
            assert row[0] == 1.0 and row[-1] == 1.0 and row[23] == 0.0 and row[24] == 0.0


def test_full_turn_wraps_around():
    ranges = np.full(N_RAYS, 3.0)
    ranges[-30:] = 3.5  # just below +pi, neighbours of ray 0 (at -pi)
    idx, c = cut(ranges)
    assert c[0, 0] == pytest.approx(0.5)  # the window of ray 0 wraps onto the last rays


def test_partial_fan_outside_counts_as_far():
    angles = np.linspace(-np.pi / 2, np.pi / 2, 361)
    idx, c = cut(np.full(361, 3.0), angles)
    assert c[0, 0] == 1.0 and c[0, -1] == 0.0
    assert c[-1, -1] == 1.0 and c[-1, 0] == 0.0
    np.testing.assert_array_equal(c[180], 0.0)


def test_point_xy_and_polar_frame_round_trip():
    ranges = np.full(N_RAYS, np.inf)
    ranges[[0, 360, 540]] = [1.0, 2.0, 3.0]  # behind, ahead, to the left
    xy = point_xy(ANGLES, ranges, np.array([0, 360, 540]))
    np.testing.assert_allclose(xy, [[-1.0, 0.0], [2.0, 0.0], [0.0, 3.0]], atol=1e-12)
    rng = np.random.default_rng(0)
    d, phi = rng.normal(size=(20, 2)), rng.uniform(-np.pi, np.pi, 20)
    np.testing.assert_allclose(from_polar_frame(to_polar_frame(d, phi), phi), d, atol=1e-12)
    # along the ray = radial: a point ahead at phi=0 moved 0.1 m further is (+0.1, 0)
    np.testing.assert_allclose(to_polar_frame(np.array([[0.0, 0.1]]), np.array([np.pi / 2])), [[0.1, 0.0]],
                               atol=1e-12)
