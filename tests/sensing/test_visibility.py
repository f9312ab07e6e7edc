"""Tests for socialfg.sensing.visibility: blind-spot grid and per-person visibility."""
from dataclasses import replace

import numpy as np
import pytest

from socialfg.config import SensingConfig
from socialfg.sensing import (BlindSpotMapper, blind_spot_grid, body_circles, local_grid,
                              person_visibility, simulate_scan)
from socialfg.types import GridSpec, Obstacles

CFG = SensingConfig()
BODY = replace(CFG, body_model="body")
NO_WALLS = Obstacles()


def _scan(pose, pos, ids, cfg=BODY, walls=NO_WALLS):
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    ids = np.asarray(ids, dtype=np.int64)
    circles, owner = body_circles(pos, np.zeros_like(pos), np.zeros(len(pos)), ids, 0.0, cfg=cfg)
    return simulate_scan(np.asarray(pose, float), circles, owner, walls, t=0.0, cfg=cfg), circles, owner


def _cell(bsg, xy):
    iy, ix, inside = bsg.grid.to_index(np.array([xy]))
    assert inside[0]
    return bsg.p_unseen[iy[0], ix[0]]


def test_local_grid_default_shape():
    g = local_grid(np.array([2.0, 3.0]), CFG)
    assert g.shape == (128, 128)
    np.testing.assert_allclose(g.origin, [-6.0, -5.0])


@pytest.mark.parametrize("theta", [0.0, np.pi / 2, -2.0])
def test_free_in_front_shadow_behind(theta):
    fwd = np.array([np.cos(theta), np.sin(theta)])
    robot = np.array([0.3, -0.4])
    scan, _, _ = _scan([*robot, theta], [robot + 3.0 * fwd], [1])
    bsg = blind_spot_grid(scan, local_grid(robot, BODY), cfg=BODY)
    assert _cell(bsg, robot + 1.5 * fwd) == 0.0
    assert _cell(bsg, robot + 2.6 * fwd) == 0.0
    assert _cell(bsg, robot + 3.0 * fwd) == 1.0  # the person's own cell
    assert _cell(bsg, robot + 4.5 * fwd) == 1.0  # shadow
    assert _cell(bsg, robot + 7.5 * fwd) == 1.0
    side = np.array([-fwd[1], fwd[0]])
    assert _cell(bsg, robot + 4.5 * side) == 0.0
    assert _cell(bsg, robot + [7.8, 7.8]) == 1.0  # grid corner, beyond range
    np.testing.assert_array_equal(bsg.seen_free, bsg.p_unseen == 0.0)


def test_empty_world_sees_everything_in_range():
    robot = np.array([1.0, 1.0])
    # Robot at a cell centre, so its own cell is within range_min.
    grid = GridSpec(robot - 64.5 / 8, 8.0, (129, 129))
    scan, _, _ = _scan([*robot, 0.4], np.zeros((0, 2)), [])
    bsg = blind_spot_grid(scan, grid, cfg=CFG)
    rho = np.linalg.norm(grid.centers() - robot, axis=-1)
    expected = (rho >= CFG.range_min_m) & (rho <= CFG.range_max_m)
    np.testing.assert_array_equal(bsg.seen_free, expected)
    assert bsg.p_unseen[64, 64] == 1.0
    assert set(np.unique(bsg.p_unseen)) == {0.0, 1.0}


def test_wall_shadow():
    walls = Obstacles(np.array([[[2.0, -8.0], [2.0, 8.0]]]))
    scan, _, _ = _scan([0.0, 0.0, 0.0], np.zeros((0, 2)), [], walls=walls)
    bsg = blind_spot_grid(scan, local_grid(np.zeros(2), CFG), cfg=CFG)
    assert _cell(bsg, [1.5, 0.5]) == 0.0
    assert _cell(bsg, [2.5, 0.5]) == 1.0
    assert _cell(bsg, [-5.0, 0.5]) == 0.0


def test_mapper_cache_matches_fresh():
    mapper = BlindSpotMapper(cfg=BODY)
    for k, robot in enumerate([np.zeros(2), np.array([3.3, -1.7]), np.array([-2.0, 5.0])]):
        scan, _, _ = _scan([*robot, 0.5 * k], [robot + [2.0, 0.5], robot + [-1.0, 3.0]], [1, 2])
        grid = local_grid(robot, BODY)
        a = mapper(scan, grid)
        b = blind_spot_grid(scan, grid, cfg=BODY)
        np.testing.assert_array_equal(a.p_unseen, b.p_unseen)


def test_partial_fov():
    cfg = replace(CFG, fov_deg=180.0, n_rays=360)
    scan, _, _ = _scan([0.0, 0.0, 0.0], np.zeros((0, 2)), [], cfg=cfg)
    bsg = blind_spot_grid(scan, local_grid(np.zeros(2), cfg), cfg=cfg)
    assert _cell(bsg, [3.0, 0.5]) == 0.0
    assert _cell(bsg, [-3.0, 0.5]) == 1.0


def test_lone_person_fully_visible():
    scan, c, o = _scan([0.0, 0.0, 0.0], [[3.0, 1.0]], [4], cfg=CFG)
    frac, n_hit, n_sub = person_visibility(scan, c, o, np.array([4]), cfg=CFG)
    assert n_sub[0] > 3 and frac[0] == 1.0 and n_hit[0] == n_sub[0]


def test_person_behind_another_hidden():
    scan, c, o = _scan([0.0, 0.0, 0.0], [[2.0, 0.0], [4.0, 0.0]], [1, 2])
    frac, n_hit, n_sub = person_visibility(scan, c, o, np.array([1, 2]), cfg=BODY)
    assert frac.tolist() == [1.0, 0.0]
    assert n_hit[1] == 0 and n_sub[1] > 0


def test_half_hidden():
    # Front person's edge at bearing 0 covers the upper half of the back person's extent.
    a = np.arcsin(0.2 / 2.0)
    scan, c, o = _scan([0.0, 0.0, 0.0], [[2 * np.cos(a), 2 * np.sin(a)], [4.0, 0.0]], [1, 2])
    frac, _, n_sub = person_visibility(scan, c, o, np.array([2, 1]), cfg=BODY)
    assert frac[0] == pytest.approx(0.5, abs=0.1)
    assert frac[1] == 1.0


def test_out_of_range_and_absent_people():
    scan, c, o = _scan([0.0, 0.0, 0.0], [[9.0, 0.0], [2.0, 0.0]], [1, 2])
    frac, n_hit, n_sub = person_visibility(scan, c, o, np.array([1, 2, 77]), cfg=BODY)
    assert n_sub.tolist()[0] == 0 and n_sub[2] == 0 and n_sub[1] > 0
    assert frac[0] == 0.0 and frac[2] == 0.0 and frac[1] == 1.0
    assert n_hit.dtype == np.int64 and n_sub.dtype == np.int64
    assert not np.any(np.isnan(frac))


def test_both_legs_count_once():
    scan, c, o = _scan([0.0, 0.0, 0.0], [[3.0, 0.0]], [1], cfg=CFG)  # heading 0: legs side by side
    _, n_hit, n_sub = person_visibility(scan, c, o, np.array([1]), cfg=CFG)
    assert n_hit[0] == np.sum(scan.hit_agent == 1) == n_sub[0]


def _reference_blind_spot(scan, grid, cfg):
    """Per-cell loop: nearest ray by wrapped angle; outside a partial fan beyond half a step."""
    step = scan.angles[1] - scan.angles[0]
    full = abs(step * len(scan.angles) - 2 * np.pi) < 1e-9
    out = np.zeros(grid.shape, dtype=bool)
    for iy, y in enumerate(grid.ys()):
        for ix, x in enumerate(grid.xs()):
            dx, dy = x - scan.pose[0], y - scan.pose[1]
            rho = np.hypot(dx, dy)
            diff = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - scan.pose[2] - scan.angles))))
            i = int(np.argmin(diff))
            if not full and diff[i] > step / 2:
                continue
            reach = scan.ranges[i] - 1 / grid.cells_per_m if np.isfinite(scan.ranges[i]) else cfg.range_max_m
            out[iy, ix] = cfg.range_min_m <= rho <= min(reach, cfg.range_max_m)
    return out


@pytest.mark.parametrize("cfg", [BODY, replace(BODY, fov_deg=200.0, n_rays=333)], ids=["full", "partial"])
def test_blind_spot_matches_per_cell_loop(cfg):
    rng = np.random.default_rng(3)
    robot = np.array([0.4, -0.3])
    people = robot + rng.uniform(-4, 4, (12, 2))
    walls = Obstacles(np.array([[[-4.0, 3.0], [4.0, 3.5]]]))
    scan, _, _ = _scan([*robot, 2.9], people, np.arange(12), cfg=cfg, walls=walls)
    grid = local_grid(robot, replace(cfg, window_half_m=5.0, cells_per_m=4.0))
    bsg = blind_spot_grid(scan, grid, cfg=cfg)
    ref = _reference_blind_spot(scan, grid, cfg)
    assert np.sum(bsg.seen_free != ref) <= 2  # ties at exact half-ray bearings only
    assert 0.2 < ref.mean() < 0.9


def _shadow(bsg, xy):
    iy, ix, inside = bsg.grid.to_index(np.array([xy]))
    assert inside[0]
    return bsg.shadow_range[iy[0], ix[0]]


def test_shadow_range_is_the_return_on_the_cells_ray():
    """Behind a person the shadow range is the person's front surface; behind a wall the wall's
    range; on a ray with no return, and outside a partial field of view, inf."""
    walls = Obstacles(np.array([[[5.0, -8.0], [5.0, 8.0]]]))
    cfg = replace(BODY, fov_deg=180.0, n_rays=720)
    scan, _, _ = _scan([0.0, 0.0, 0.0], [[2.0, 0.0]], [1], cfg=cfg, walls=walls)
    bsg = blind_spot_grid(scan, local_grid(np.zeros(2), cfg), cfg=cfg)
    front = scan.ranges[np.argmin(np.abs(scan.angles))]
    assert 1.6 < front < 2.0  # the body's front
    assert _shadow(bsg, [3.5, 0.0]) == pytest.approx(front, abs=0.02)  # behind the person
    assert _shadow(bsg, [6.0, 3.0]) == pytest.approx(5.0 / np.cos(np.arctan2(3.0, 6.0)), abs=0.03)  # the wall
    assert np.isinf(_shadow(bsg, [-3.0, 0.5]))  # behind the robot: outside the 180 degree field of view
    open_scan, _, _ = _scan([0.0, 0.0, 0.0], np.zeros((0, 2)), [], cfg=cfg)
    assert np.isinf(blind_spot_grid(open_scan, local_grid(np.zeros(2), cfg), cfg=cfg).shadow_range).all()
    cached = BlindSpotMapper(cfg=cfg)(scan, local_grid(np.zeros(2), cfg))
    np.testing.assert_array_equal(cached.shadow_range, bsg.shadow_range)
