"""Tests for socialfg.sensing.lidar: ray casting, leg circles, noise."""
from dataclasses import replace

import numpy as np
import pytest

from socialfg.config import SensingConfig
from socialfg.sensing import body_circles, person_visibility, scan_angles, simulate_scan
from socialfg.types import Obstacles

CFG = SensingConfig()
NO_WALLS = Obstacles()


def _reference_scan(pose, circles, owner, segments, cfg):
    """Slow per-ray loop: quadratic for circles, 2x2 solve for segments."""
    fov = np.deg2rad(cfg.fov_deg)
    angles = -fov / 2 + np.arange(cfg.n_rays) * (fov / cfg.n_rays)
    ranges = np.full(len(angles), np.inf)
    hit = np.full(len(angles), -1)
    o = pose[:2]
    for i, a in enumerate(angles):
        u = np.array([np.cos(a + pose[2]), np.sin(a + pose[2])])
        best, who = np.inf, -1
        for (cx, cy, r), agent in zip(circles, owner):
            d = o - np.array([cx, cy])
            # |o + s u - c|^2 = r^2  ->  s^2 + 2 (u.d) s + |d|^2 - r^2 = 0
            bb, cc = 2 * u @ d, d @ d - r * r
            disc = bb * bb - 4 * cc
            if cc > 0 and disc >= 0:
                s = (-bb - np.sqrt(disc)) / 2
                if 0 <= s < best:
                    best, who = s, agent
        for p, q in segments:
            m = np.column_stack([u, p - q])
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            s, lam = np.linalg.solve(m, p - o)
            if s >= 0 and 0 <= lam <= 1 and s < best:
                best, who = s, -1
        if cfg.range_min_m <= best <= cfg.range_max_m:
            ranges[i], hit[i] = best, who
    return ranges, hit


@pytest.mark.parametrize("seed,cfg", [(0, CFG), (1, CFG), (2, CFG),
                                      (3, replace(CFG, fov_deg=200.0, n_rays=333))],
                         ids=["full-0", "full-1", "full-2", "partial-fov"])
def test_matches_brute_force(seed, cfg):
    rng = np.random.default_rng(seed)
    c = 40
    centres = rng.uniform(-9, 9, (c, 2))
    radius = rng.uniform(0.05, 0.4, c)
    keep = np.hypot(*(centres - [0.3, -0.2]).T) > radius + 0.05
    circles = np.column_stack([centres, radius])[keep]
    owner = rng.integers(0, 15, len(circles))
    segments = rng.uniform(-9, 9, (5, 2, 2))
    pose = np.array([0.3, -0.2, rng.uniform(-np.pi, np.pi)])
    scan = simulate_scan(pose, circles, owner, Obstacles(segments), t=0.0, cfg=cfg)
    ref_r, ref_hit = _reference_scan(pose, circles, owner, segments, cfg)
    np.testing.assert_array_equal(np.isfinite(scan.ranges), np.isfinite(ref_r))
    fin = np.isfinite(ref_r)
    assert fin.sum() > 50
    np.testing.assert_allclose(scan.ranges[fin], ref_r[fin], atol=1e-9)
    np.testing.assert_array_equal(scan.hit_agent, ref_hit)


def test_angles_cover_full_turn_with_forward_ray():
    a = scan_angles(CFG)
    assert a.shape == (720,)
    assert a[0] == pytest.approx(-np.pi)
    assert np.diff(a) == pytest.approx(np.full(719, np.deg2rad(0.5)))
    assert a[360] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.5])
def test_circle_straight_ahead(theta):
    d, r = 3.0, 0.2
    pose = np.array([1.0, -2.0, theta])
    centre = pose[:2] + d * np.array([np.cos(theta), np.sin(theta)])
    circles = np.array([[*centre, r]])
    scan = simulate_scan(pose, circles, np.array([7]), NO_WALLS, t=0.0, cfg=CFG)
    assert scan.ranges[360] == pytest.approx(d - r)
    assert scan.hit_agent[360] == 7
    expected = 2 * np.arcsin(r / d) / np.deg2rad(0.5)
    assert abs(np.isfinite(scan.ranges).sum() - expected) <= 2
    assert set(scan.hit_agent[np.isfinite(scan.ranges)]) == {7}
    _, n_hit, n_sub = person_visibility(scan, circles, np.array([7]), np.array([7]), cfg=CFG)
    assert abs(n_sub[0] - expected) <= 2 and n_hit[0] == n_sub[0]


def test_perpendicular_wall():
    wall = Obstacles(np.array([[[3.0, -20.0], [3.0, 20.0]]]))
    scan = simulate_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0, np.int64), wall, t=0.0, cfg=CFG)
    a = scan.angles
    reach = np.abs(a) < np.arccos(3.0 / CFG.range_max_m) - 1e-9
    np.testing.assert_allclose(scan.ranges[reach], 3.0 / np.cos(a[reach]))
    beyond = ~reach & (np.abs(a) > np.arccos(3.0 / CFG.range_max_m) + 1e-9)
    assert np.all(np.isinf(scan.ranges[beyond]))
    assert np.all(scan.hit_agent == -1)


def test_circle_behind_wall_is_not_hit():
    wall = Obstacles(np.array([[[3.0, -2.0], [3.0, 2.0]]]))
    circles = np.array([[5.0, 0.0, 0.2]])
    scan = simulate_scan(np.zeros(3), circles, np.array([1]), wall, t=0.0, cfg=CFG)
    assert scan.ranges[360] == pytest.approx(3.0)
    assert not np.any(scan.hit_agent == 1)


def test_range_limits():
    far = np.array([[8.5, 0.0, 0.2], [0.0, 7.5, 0.2]])  # entry 8.3 (out), 7.3 (in)
    scan = simulate_scan(np.zeros(3), far, np.array([1, 2]), NO_WALLS, t=0.0, cfg=CFG)
    assert np.isinf(scan.ranges[360]) and scan.hit_agent[360] == -1
    assert scan.ranges[540] == pytest.approx(7.3) and scan.hit_agent[540] == 2
    near = np.array([[0.1, 0.0, 0.07]])  # entry at 3 cm < range_min 5 cm
    scan = simulate_scan(np.zeros(3), near, np.array([3]), NO_WALLS, t=0.0, cfg=CFG)
    assert np.isinf(scan.ranges[360]) and scan.hit_agent[360] == -1
    fin = np.isfinite(scan.ranges)
    assert np.all(scan.ranges[fin] >= CFG.range_min_m)  # only the grazing rays enter beyond 5 cm
    assert np.all(scan.hit_agent[~fin] == -1)


def test_noise_and_dropout_seeded():
    cfg = replace(CFG, range_noise_std_m=0.02, dropout_prob=0.1)
    wall = Obstacles(np.array([[[-5.0, 2.0], [5.0, 2.0]], [[-5.0, -2.0], [5.0, -2.0]]]))
    exact = simulate_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0, np.int64), wall, t=0.0, cfg=cfg)
    a = simulate_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0, np.int64), wall, t=0.0, cfg=cfg,
                      rng=np.random.default_rng(5))
    b = simulate_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0, np.int64), wall, t=0.0, cfg=cfg,
                      rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.ranges, b.ranges)
    ok = np.isfinite(exact.ranges) & np.isfinite(a.ranges)
    err = a.ranges[ok] - exact.ranges[ok]
    assert 0.01 < err.std() < 0.03
    dropped = np.isfinite(exact.ranges) & np.isinf(a.ranges)
    assert 0.05 < dropped.sum() / np.isfinite(exact.ranges).sum() < 0.15
    # Without an rng the scan is exact even when the config asks for noise.
    again = simulate_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0, np.int64), wall, t=0.0, cfg=cfg)
    np.testing.assert_array_equal(again.ranges, exact.ranges)


def test_full_dropout():
    cfg = replace(CFG, dropout_prob=1.0)
    circles = np.array([[2.0, 0.0, 0.2]])
    scan = simulate_scan(np.zeros(3), circles, np.array([1]), NO_WALLS, t=0.0, cfg=cfg,
                         rng=np.random.default_rng(0))
    assert np.all(np.isinf(scan.ranges)) and np.all(scan.hit_agent == -1)


@pytest.mark.parametrize("heading", [0.0, 1.2, -2.0])
def test_legs_across_heading(heading):
    fwd = np.array([np.cos(heading), np.sin(heading)])
    left = np.array([-fwd[1], fwd[0]])
    pos = np.array([[1.0, 2.0], [4.0, -1.0]])
    vel = np.array([[0.0, 0.0], 1.3 * fwd])  # standing, walking
    circles, owner = body_circles(pos, vel, np.full(2, heading), np.array([5, 9]), 0.37, cfg=CFG)
    assert circles.shape == (4, 3) and owner.tolist() == [5, 5, 9, 9]
    np.testing.assert_allclose(circles[:, 2], CFG.leg_radius_m)
    for k in range(2):
        l_leg, r_leg = circles[2 * k, :2], circles[2 * k + 1, :2]
        assert (l_leg - r_leg) @ left == pytest.approx(CFG.leg_separation_m)
        # Fore-aft swing in antiphase: the legs' forward offsets cancel.
        assert (l_leg - pos[k]) @ fwd == pytest.approx(-((r_leg - pos[k]) @ fwd))
    # Standing: no swing; walking: swing bounded by gait_swing_m.
    assert (circles[0, :2] - pos[0]) @ fwd == pytest.approx(0.0, abs=1e-12)
    assert abs((circles[2, :2] - pos[1]) @ fwd) <= CFG.gait_swing_m + 1e-12


def test_gait_swings_over_time():
    vel = np.array([[1.3, 0.0]])
    offs = [body_circles(np.zeros((1, 2)), vel, np.zeros(1), np.array([3]), t, cfg=CFG)[0][0, 0]
            for t in np.linspace(0, 1, 20)]
    assert max(offs) - min(offs) > CFG.gait_swing_m


def test_body_model_one_circle():
    cfg = replace(CFG, body_model="body")
    pos = np.array([[1.0, 2.0], [3.0, 4.0]])
    circles, owner = body_circles(pos, np.ones((2, 2)), np.zeros(2), np.array([1, 2]), 0.0, cfg=cfg)
    np.testing.assert_allclose(circles, [[1.0, 2.0, 0.2], [3.0, 4.0, 0.2]])
    assert owner.dtype == np.int64 and owner.tolist() == [1, 2]


def test_circle_straddling_the_first_ray_from_both_sides():
    """A leg just past -pi (behind the robot) is hit by the last rays and the first ones alike."""
    import numpy as np

    from socialfg.config import SensingConfig
    from socialfg.sensing import simulate_scan
    from socialfg.types import Obstacles

    cfg = SensingConfig()
    for y in (-0.01, 0.01):
        circles = np.array([[-3.0, y, 0.06]])
        scan = simulate_scan(np.zeros(3), circles, np.array([7]), Obstacles(), t=0.0, cfg=cfg)
        hit = np.flatnonzero(scan.hit_agent == 7)
        assert len(hit) >= 4, hit
        # brute force: every ray whose line passes within r of the centre, in front of the robot
        u = np.stack([np.cos(scan.angles), np.sin(scan.angles)], 1)
        b = u @ circles[0, :2]
        perp = np.abs(u[:, 0] * circles[0, 1] - u[:, 1] * circles[0, 0])
        expected = np.flatnonzero((b > 0) & (perp <= 0.06))
        np.testing.assert_array_equal(np.sort(hit), expected)
