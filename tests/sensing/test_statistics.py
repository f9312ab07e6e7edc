"""Tests for socialfg.sensing.statistics: segment statistics and two-sample distances."""
from dataclasses import replace

import numpy as np
import pytest

from socialfg.config import SensingConfig
from socialfg.errors import InputError
from socialfg.sensing import simulate_scan
from socialfg.sensing.statistics import (STATISTICS, compare, dropout_by_incidence, edge_veils, isolated_dropouts,
                                         ks_statistic, noise_by_range, range_jumps, scan_segments, scan_statistics,
                                         second_differences, wasserstein1)
from socialfg.types import Obstacles, Scan

STEP = np.deg2rad(0.5)


def _scan(ranges):
    r = np.asarray(ranges, dtype=np.float64)
    angles = -0.5 * len(r) * STEP + np.arange(len(r)) * STEP
    return Scan(t=0.0, pose=np.zeros(3), angles=angles, ranges=r, hit_agent=np.full(len(r), -1))


# A synthetic scan: 5 rays at 2 m, a gap, 3 rays at 3 m, one lone point at 5 m, 4 rays at 9 m (beyond 8 m).
SYNTH = [2.0] * 5 + [np.inf] + [3.0] * 3 + [5.0] + [9.0] * 4


def test_segment_widths_and_counts_of_a_known_scan():
    scan = _scan(SYNTH)
    n, w = scan_segments(scan.ranges, scan.angles)
    np.testing.assert_array_equal(n, [5, 3, 1])  # the 9 m segment is beyond 8 m
    # Equal ranges: the chord between the end points is 2 r sin((n - 1) step / 2).
    np.testing.assert_allclose(w, [2 * 2.0 * np.sin(2 * STEP), 2 * 3.0 * np.sin(STEP), 0.0], atol=1e-12)


def test_a_jump_splits_a_segment_and_a_small_step_does_not():
    scan = _scan([2.0, 2.1, 2.2, 2.5, 2.6])  # steps of 0.1 link (<= 0.13), 0.3 breaks
    n, _ = scan_segments(scan.ranges, scan.angles)
    np.testing.assert_array_equal(n, [3, 2])


def test_range_jumps_skip_missing_rays():
    np.testing.assert_allclose(range_jumps(np.array([1.0, 1.5, np.inf, 2.0, 2.25, 9.0])), [0.5, 0.25])


def test_scan_statistics_pool_over_scans():
    st = scan_statistics([_scan(SYNTH), _scan([np.inf] * 14)])
    np.testing.assert_allclose(st.no_return_frac, [1 / 14, 1.0])
    np.testing.assert_array_equal(st.points_per_segment, [5, 3, 1])
    assert len(st.segment_width_m) == 2  # single points have no width
    assert set(STATISTICS) == {f for f in st.__slots__}
    with pytest.raises(InputError, match="unknown scan statistic"):
        st.get("widths")


def test_isolated_dropouts_and_veils():
    assert isolated_dropouts(np.array([2.0, np.inf, 2.01, 2.0, 2.0, np.inf, 5.0])) == (1, 2)
    # Clean edge 2 m -> 4 m between runs of 4 returns: once with a lone point at 3 m, once without.
    veiled = np.r_[[2.0] * 4, 3.0, [4.0] * 4]
    clean = np.r_[[2.0] * 4, [4.0] * 4]
    assert edge_veils(veiled) == (1, 0) and edge_veils(clean) == (0, 1)
    assert edge_veils(np.r_[[2.0] * 2, 3.0, [4.0] * 4]) == (0, 0)  # a short run is no clean edge


def test_second_differences_recover_the_noise():
    rng = np.random.default_rng(0)
    r = np.r_[np.full(4000, 1.5), np.full(4000, 4.0)] + rng.normal(0, 1, 8000) * np.r_[np.full(4000, 0.002),
                                                                                        np.full(4000, 0.006)]
    d2, mid = second_differences(r)
    est = noise_by_range(d2, mid, np.array([0.0, 2.0, 5.0]))
    np.testing.assert_allclose(est, [0.002, 0.006], rtol=0.06)


def test_dropout_by_incidence_sees_grazing_losses():
    wall = Obstacles(np.array([[[-100.0, 1.0], [100.0, 1.0]]]))
    cfg = replace(SensingConfig(), range_noise_std_m=0.0, dropout_prob=0.0, grazing_dropout_deg=60.0)
    rng = np.random.default_rng(0)
    scans = [simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], wall, t=0.0, cfg=cfg, rng=rng) for _ in range(30)]
    n, rate = dropout_by_incidence(scans, np.array([0.0, 50.0, 70.0, 80.0]))
    assert n.min() > 0 and rate[0] == 0.0
    assert rate[2] > rate[1] > 0.0


def test_identical_samples_are_at_distance_zero():
    x = np.random.default_rng(1).normal(size=500)
    assert wasserstein1(x, x) == 0.0 and ks_statistic(x, x) == 0.0
    assert wasserstein1(x, x[::-1].copy()) == 0.0


@pytest.mark.parametrize("shift", [0.25, -1.5])
def test_shifted_samples(shift):
    a = np.arange(1024) / 1024.0  # uniform grid on [0, 1); the shifts are exact in binary
    assert wasserstein1(a, a + shift) == pytest.approx(abs(shift), abs=1e-12)
    assert ks_statistic(a, a + shift) == pytest.approx(min(abs(shift), 1.0), abs=1e-12)


def test_distances_of_unequal_samples_match_scipy():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(2)
    a, b = rng.normal(0, 1, 337), rng.gamma(2.0, 1.0, 512)
    assert wasserstein1(a, b) == pytest.approx(stats.wasserstein_distance(a, b), rel=1e-10)
    assert ks_statistic(a, b) == pytest.approx(stats.ks_2samp(a, b).statistic, rel=1e-12)


def test_compare_reports_every_statistic():
    st = scan_statistics([_scan(SYNTH)] * 3)
    c = compare(st, st)
    assert set(c) == set(STATISTICS)
    assert all(v["ks"] == 0.0 and v["w1"] == 0.0 for k, v in c.items() if v["n_sim"])


def test_empty_sample_is_an_error():
    with pytest.raises(InputError, match="empty"):
        wasserstein1(np.zeros(0), np.ones(3))
