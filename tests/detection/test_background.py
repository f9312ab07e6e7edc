"""Static-return map: a wall and a chair leg become static, a walker does not; causality; moving laser."""
import dataclasses

import numpy as np
import pytest

from socialfg.config import BackgroundConfig, SensingConfig
from socialfg.detection.background import (StaticReturnMap, background_mask, own_returns_static, reject_background,
                                           reject_background_sequence, static_points)
from socialfg.errors import ConfigError, ShapeError
from socialfg.sensing import simulate_scan
from socialfg.types import Detections, Obstacles, Scan

SENSING = SensingConfig()  # 720 rays over 360 degrees, 8 m range
CFG = BackgroundConfig(enabled=True)  # 0.1 m cells, static after 20 observations at ratio 0.5
WALL = Obstacles(np.array([[[-6.0, 4.04], [6.0, 4.04]]]))  # y = 4.04 m, inside a row of cells
CHAIR = np.array([[2.0, 1.0, 0.02]])  # a 4 cm chair leg at (2, 1)
N_SCANS = 50


def walker(k: int) -> np.ndarray:
    """A 0.15 m body at scan ``k`` walking along y = 2 from x = -3 to x = 3 (0.12 m per scan)."""
    return np.array([[-3.0 + 6.0 * k / (N_SCANS - 1), 2.0, 0.15]])


def room_scan(k: int, *, pose=(0.0, 0.0, 0.0), walls: Obstacles = WALL, chair: bool = True,
              person: bool = True) -> Scan:
    """Scan ``k`` of the room: a wall, the chair leg and the walker, seen from ``pose``."""
    circles = np.concatenate([CHAIR if chair else np.zeros((0, 3)), walker(k) if person else np.zeros((0, 3))])
    owner = np.array(([-1] if chair else []) + ([7] if person else []), dtype=np.int64)
    return simulate_scan(np.asarray(pose, float), circles, owner, walls, t=0.1 * k, cfg=SENSING)


def dets(t: float, pos) -> Detections:
    pos = np.asarray(pos, float).reshape(-1, 2)
    m = len(pos)
    return Detections(t, pos, np.arange(2 * m, dtype=float).reshape(m, 2), np.broadcast_to(np.eye(2), (m, 2, 2)),
                      np.linspace(0.9, 0.6, m), np.arange(10, 10 + m, dtype=np.int64))


@pytest.fixture(scope="module")
def room_map() -> StaticReturnMap:
    return StaticReturnMap.from_scans([room_scan(k) for k in range(N_SCANS)], CFG)


def test_wall_and_chair_leg_are_static_the_walker_is_not(room_map):
    assert room_map.n_scans == N_SCANS
    # the wall in front of the laser, where nothing ever hides it
    assert room_map.static_mask_of([[0.5, 4.04], [-4.0, 4.04]]).all()
    assert room_map.near_static([[2.0, 1.0]], 0.1).all()  # the chair leg's cell or a neighbour
    # every position of the walker's path, with the tolerance of the rejection radius
    path = np.array([walker(k)[0, :2] for k in range(N_SCANS)])
    assert not room_map.near_static(path, CFG.radius_m).any()
    # the walker's cells were hit, but seen through far more often
    hits, obs = room_map.counts(path - [0.0, 0.15])
    assert hits.max() >= 1 and np.all(hits < CFG.static_ratio * obs)
    # free space in the room is not static
    assert not room_map.near_static([[0.0, 1.0], [-2.0, 3.0]], 0.2).any()
    centres = room_map.static_cells()
    assert np.all((np.abs(centres[:, 1] - 4.05) < 0.01) | (np.linalg.norm(centres - CHAIR[0, :2], axis=1) < 0.15))


def test_a_surface_on_a_cell_boundary_is_caught_within_the_radius():
    # Returns at y = 4.0 +- round-off split between two rows; the row behind is observed only when
    # hit, so it turns static, and the rejection radius covers the row in front.
    walls = Obstacles(np.array([[[-6.0, 4.0], [6.0, 4.0]]]))
    m = StaticReturnMap.from_scans([room_scan(k, walls=walls) for k in range(N_SCANS)], CFG)
    assert m.near_static([[0.5, 3.95], [-4.0, 3.95], [3.0, 3.95]], 0.15).all()


def test_reject_background_drops_the_chair_and_keeps_the_walker(room_map):
    d = dets(1.5, [[5.0, 5.0], [2.05, 1.02], walker(20)[0, :2]])  # outside the map, chair leg, walker
    out = reject_background(d, room_map, CFG)
    assert out.t == d.t and len(out) == 2
    np.testing.assert_array_equal(out.pos, d.pos[[0, 2]])
    for name in ("vel", "cov", "score", "track_id"):
        np.testing.assert_array_equal(getattr(out, name), getattr(d, name)[[0, 2]])
    assert len(reject_background(dets(0.0, np.zeros((0, 2))), room_map, CFG)) == 0


def test_support_rule_keeps_a_person_beside_the_chair_and_drops_the_chair(room_map):
    # A person stands 0.27 m from the chair leg (the map never saw them: their cells are seen
    # through in every mapped scan). The centre rule drops them (a static cell within 0.3 m of the
    # centre); by the returns they stand on, they are not background and the chair still is.
    person = np.array([[2.0, 1.32, 0.12]])
    scan = simulate_scan(np.zeros(3), np.concatenate([CHAIR, person]), np.array([-1, 9]), WALL, t=9.0, cfg=SENSING)
    d = dets(9.0, [[2.0, 1.32], [2.02, 0.98], [2.2, 1.1], [-2.0, 3.0]])  # person, chair, behind chair, free
    share, count = own_returns_static(scan, room_map, d.pos, CFG.support_m)
    assert count[0] >= 3 and share[0] == 0.0  # the person's own returns: none static
    assert count[1] >= 1 and share[1] == 1.0  # the chair's: all static
    assert count[2] == 0 and count[3] == 0  # no return of their own within 0.2 m
    np.testing.assert_array_equal(background_mask(d, room_map, CFG), [True, True, True, False])  # centre rule
    np.testing.assert_array_equal(background_mask(d, room_map, CFG, scan), [False, True, True, False])
    out = reject_background(d, room_map, CFG, scan)
    np.testing.assert_array_equal(out.track_id, d.track_id[[0, 3]])
    centre_only = dataclasses.replace(CFG, support_m=0.0)
    np.testing.assert_array_equal(background_mask(d, room_map, centre_only, scan), [True, True, True, False])
    # the share threshold is what decides: above the chair's share nothing is background by support
    lax = dataclasses.replace(CFG, support_static_fraction=1.0)
    assert background_mask(d, room_map, lax, scan)[1]  # 1.0 of 1.0 still counts
    assert not background_mask(dets(9.0, np.zeros((0, 2))), room_map, CFG, scan).size


def test_static_points_flags_the_wall_rays_only(room_map):
    scan = room_scan(20)
    flag = static_points(scan, room_map)
    ok = np.isfinite(scan.ranges)
    assert not flag[~ok].any()
    assert not flag[scan.hit_agent == 7].any()  # the walker
    wall_rays = ok & (scan.hit_agent == -1) & (np.abs(scan.angles - np.pi / 2) < 0.5)
    assert flag[wall_rays].mean() > 0.9
    near = static_points(scan, room_map, radius_m=0.15)
    assert np.all(near >= flag) and not near[scan.hit_agent == 7].any()


def test_open_room_no_return_rays_see_free_space():
    # No wall: the rays past the walker return nothing. Counted as free out to no_return_free_m,
    # the walker's cells are seen through; counted as nothing, they are seen only when occupied.
    scans = [room_scan(k, walls=Obstacles(), chair=False) for k in range(N_SCANS)]
    path = np.array([walker(k)[0, :2] for k in range(N_SCANS)]) - [0.0, 0.15]  # the near surface
    blind = StaticReturnMap.from_scans(scans, dataclasses.replace(CFG, no_return_free_m=0.0, min_observed=1))
    assert blind.static_mask_of(path).mean() > 0.9
    seeing = StaticReturnMap.from_scans(scans, dataclasses.replace(CFG, min_observed=1))
    assert not seeing.near_static(path, 0.2).any()


def test_online_map_is_causal():
    k = 20
    scans = [room_scan(i) for i in range(N_SCANS)]
    # the future is altered: a new wall at y = 1.54 stands for the last 30 scans
    altered = scans[:k] + [room_scan(i, walls=Obstacles(np.array([[[-6, 1.54], [6, 1.54]]])))
                           for i in range(k, N_SCANS)]
    online = dataclasses.replace(CFG, offline=False)
    d = [dets(s.t, [[2.05, 1.02], [0.0, 1.5], walker(i)[0, :2]]) for i, s in enumerate(scans)]
    a = reject_background_sequence(scans, d, online)
    b = reject_background_sequence(altered, d, online)
    for i in range(k):
        np.testing.assert_array_equal(a[i].pos, b[i].pos)
    assert not all(np.array_equal(a[i].pos, b[i].pos) for i in range(k, N_SCANS))  # the future does matter
    # the online map learns: the chair leg survives the first scans and is dropped once known
    assert len(a[0]) == 3 and len(a[-1]) == 2
    # the map after k updates holds exactly the counts of the first k scans
    m = StaticReturnMap(CFG)
    for s in altered[:k]:
        m.update(s)
    ref = StaticReturnMap.from_scans(scans[:k], CFG)
    probe = np.stack(np.meshgrid(np.arange(-6, 6, 0.1), np.arange(-6, 6, 0.1)), axis=-1).reshape(-1, 2) + 0.05
    for x, y in zip(m.counts(probe), ref.counts(probe)):
        np.testing.assert_array_equal(x, y)
    # offline knows the chair from the first scan on
    assert len(reject_background_sequence(scans, d, CFG)[0]) == 2


def test_moving_laser_maps_the_post_to_the_same_world_cell():
    post = np.array([[2.05, 1.05, 0.04]])  # inside cell (20, 10): every return lands in it
    walls = Obstacles(np.array([[[-6.0, 4.04], [16.0, 4.04]]]))

    def scan(pose, k):
        return simulate_scan(np.asarray(pose, float), post, np.array([-1]), walls, t=0.1 * k, cfg=SENSING)

    still = StaticReturnMap.from_scans([scan((0.0, 0.0, 0.0), k) for k in range(40)], CFG)
    # drives 8 m along x while turning: every pose differs, the map must grow as it goes
    poses = [(-1.0 + 0.2 * k, -0.5 + 0.01 * k, 0.05 * k) for k in range(40)]
    moving = StaticReturnMap.from_scans([scan(p, k) for k, p in enumerate(poses)], CFG)
    for m in (still, moving):
        assert m.static_mask_of(post[:, :2]).all()
        np.testing.assert_allclose(m.static_cells()[np.linalg.norm(m.static_cells() - post[0, :2], axis=1) < 0.3],
                                   post[:, :2])
    assert moving.static_mask_of([[8.0, 4.04]]).all()  # the far end of the wall, seen late in the drive
    assert not still.near_static([[8.0, 4.04]], 0.2).any()  # beyond the still laser's 8 m
    assert not moving.near_static([[2.0, 2.0], [4.0, 0.0]], 0.2).any()


def test_min_observed_and_ratio():
    scans = [room_scan(k) for k in range(N_SCANS)]
    few = StaticReturnMap.from_scans(scans[:CFG.min_observed - 1], CFG)
    assert len(few.static_cells()) == 0  # nothing was seen often enough
    strict = StaticReturnMap.from_scans(scans, dataclasses.replace(CFG, static_ratio=1.0))
    loose = StaticReturnMap.from_scans(scans, CFG)
    assert 0 < len(strict.static_cells()) <= len(loose.static_cells())


def test_bad_config_and_scan():
    with pytest.raises(ConfigError):
        StaticReturnMap(dataclasses.replace(CFG, cell_m=0.0))
    with pytest.raises(ConfigError):
        StaticReturnMap(dataclasses.replace(CFG, no_return_free_m=-1.0))
    s = room_scan(0)
    bent = Scan(s.t, s.pose, np.abs(s.angles) ** 1.01 * np.sign(s.angles), s.ranges, s.hit_agent)
    with pytest.raises(ShapeError):
        StaticReturnMap(CFG).update(bent)
    with pytest.raises(ShapeError):
        reject_background_sequence([s], [], CFG)


def test_a_scan_without_returns_counts_as_seen():
    s = room_scan(0)
    empty = Scan(s.t, s.pose, s.angles, np.full(len(s.angles), np.inf), s.hit_agent)
    m = StaticReturnMap(CFG)
    m.update(empty)
    assert m.n_scans == 1
    hits, obs = m.counts([[1.0, 1.0], [20.0, 0.0]])
    assert hits.tolist() == [0, 0] and obs.tolist() == [1, 0]
