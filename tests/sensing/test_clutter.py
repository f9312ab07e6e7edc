"""Tests for socialfg.sensing.clutter and the realism options of simulate_scan / scan_frames."""
from dataclasses import replace

import numpy as np
import pytest

from socialfg.config import SensingConfig, load_config
from socialfg.sensing import ClutterLayout, clutter_layout, scan_frames, simulate_scan
from socialfg.sensing.lidar import grazing_dropout_prob, ray_segment_hit
from socialfg.types import Obstacles, Scan, Trajectories

CFG = SensingConfig()
EXACT = replace(CFG, range_noise_std_m=0.0, dropout_prob=0.0)  # rng given, but no noise, no dropouts
FORWARD = 360  # the ray straight ahead of the default 720-ray fan


def _old_simulate_scan(pose, circles, owner, obstacles, *, t, cfg, rng=None):
    """simulate_scan as it was before the realism options (verbatim computation)."""
    from socialfg.sensing.lidar import ray_circle_pairs, scan_angles

    pose = np.asarray(pose, dtype=np.float64).reshape(3)
    origin = pose[:2]
    angles = scan_angles(cfg)
    r = len(angles)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    owner = np.asarray(owner, dtype=np.int64).reshape(-1)
    ranges = np.full(r, np.inf)
    hit = np.full(r, -1, dtype=np.int64)
    ray, circle, s = ray_circle_pairs(pose, angles, circles, range_max_m=cfg.range_max_m)
    if len(ray):
        order = np.lexsort((s, ray))
        ray, circle, s = ray[order], circle[order], s[order]
        first = np.r_[True, ray[1:] != ray[:-1]]
        ranges[ray[first]] = s[first]
        hit[ray[first]] = owner[circle[first]]
    if len(obstacles.segments):
        world = angles + pose[2]
        dirs = np.column_stack([np.cos(world), np.sin(world)])
        wall = ray_segment_hit(origin, dirs, obstacles.segments).min(axis=1)
        closer = wall < ranges
        ranges = np.where(closer, wall, ranges)
        hit = np.where(closer, -1, hit)
    out = (ranges < cfg.range_min_m) | (ranges > cfg.range_max_m)
    ranges = np.where(out, np.inf, ranges)
    hit = np.where(out, -1, hit)
    if rng is not None:
        noise = rng.normal(0.0, 1.0, size=r) * cfg.range_noise_std_m
        drop = rng.random(r) < cfg.dropout_prob
        ranges = np.where(np.isfinite(ranges), np.maximum(ranges + noise, cfg.range_min_m), np.inf)
        ranges = np.where(drop, np.inf, ranges)
        hit = np.where(drop, -1, hit)
    return Scan(t=float(t), pose=pose, angles=angles, ranges=ranges, hit_agent=hit)


def _random_scene(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-7, 7, (40, 2))
    radius = rng.uniform(0.05, 0.4, 40)
    keep = np.hypot(*centres.T) > radius + 0.05
    circles = np.column_stack([centres, radius])[keep]
    return circles, rng.integers(0, 15, len(circles)), Obstacles(rng.uniform(-9, 9, (5, 2, 2)))


def _room_table():
    """Two walkers crossing a 10 m x 6 m walled room along y = 0 and x = 0 (10 fps)."""
    n = 60
    s = np.linspace(-4.0, 4.0, n)
    frame = np.repeat(np.arange(n), 2)
    ids = np.tile([1, 2], n)
    pos = np.zeros((2 * n, 2))
    pos[0::2] = np.column_stack([s, np.zeros(n)])
    pos[1::2] = np.column_stack([np.zeros(n), 0.6 * s])
    vel = np.zeros((2 * n, 2))
    vel[0::2] = [1.35, 0.0]
    vel[1::2] = [0.0, 0.81]
    traj = Trajectories(frame, frame / 10.0, ids, pos, vel, 10.0, "room")
    walls = Obstacles(np.array([[[-5.5, -3.4], [5.5, -3.4]], [[-5.5, 3.4], [5.5, 3.4]],
                                [[-5.5, -3.4], [-5.5, 3.4]], [[5.5, -3.4], [5.5, 3.4]]]))
    return traj, walls


def _point_segment_distance(p, seg):
    a, b = seg[:2], seg[2:]
    e = b - a
    lam = np.clip((p - a) @ e / (e @ e), 0.0, 1.0)
    return np.hypot(*(p - a - lam[:, None] * e).T)


# --- ray casting of clutter -------------------------------------------------------------------

def test_clutter_leg_is_hit_at_its_range_and_is_nobody():
    # A table leg (r 2 cm) 3 m ahead; a person (id 7) behind it at 5 m is hidden by it.
    clutter = ClutterLayout(circles=[[3.0, 0.0, 0.02]])
    person = np.array([[5.0, 0.0, 0.06]])
    scan = simulate_scan([0.0, 0.0, 0.0], person, [7], Obstacles(), t=0.0, cfg=CFG, clutter=clutter)
    assert scan.ranges[FORWARD] == pytest.approx(2.98, abs=1e-12)
    assert scan.hit_agent[FORWARD] == -1
    # The person is still seen where the leg does not cover it (0.5 deg at 5 m = 4.4 cm per ray).
    assert 7 in scan.hit_agent


def test_person_in_front_of_clutter_keeps_their_id():
    clutter = ClutterLayout(circles=[[3.0, 0.0, 0.3]])
    scan = simulate_scan([0.0, 0.0, 0.0], [[1.5, 0.0, 0.06]], [4], Obstacles(), t=0.0, cfg=CFG, clutter=clutter)
    assert scan.hit_agent[FORWARD] == 4 and scan.ranges[FORWARD] == pytest.approx(1.44)


def test_clutter_segment_is_opaque_like_a_wall():
    clutter = ClutterLayout(segments=[[2.0, -0.1, 2.0, 0.1]])  # a door frame stub facing the sensor
    scan = simulate_scan([0.0, 0.0, 0.0], [[4.0, 0.0, 0.2]], [3], Obstacles(), t=0.0, cfg=CFG, clutter=clutter)
    assert scan.ranges[FORWARD] == pytest.approx(2.0) and scan.hit_agent[FORWARD] == -1


def test_glass_returns_nothing_and_hides_what_is_behind():
    wall = Obstacles(np.array([[[4.0, -3.0], [4.0, 3.0]]]))
    person = np.array([[3.0, 0.0, 0.2]])
    glass = ClutterLayout(glass=[[2.0, -1.0, 2.0, 1.0]])  # spans +-26.6 deg at 2 m
    plain = simulate_scan([0.0, 0.0, 0.0], person, [5], wall, t=0.0, cfg=CFG)
    scan = simulate_scan([0.0, 0.0, 0.0], person, [5], wall, t=0.0, cfg=CFG, clutter=glass)
    bearing = np.abs(scan.angles)
    behind = bearing < np.arctan2(1.0, 2.0) - 1e-6
    beside = (bearing > np.arctan2(1.0, 2.0) + 1e-6) & (bearing < np.arctan2(3.0, 4.0))
    assert plain.hit_agent[FORWARD] == 5  # without glass the person is seen ...
    assert np.all(np.isinf(scan.ranges[behind])) and np.all(scan.hit_agent[behind] == -1)  # ... not behind glass
    np.testing.assert_array_equal(scan.ranges[beside], plain.ranges[beside])  # the wall beside the pane


def test_glass_behind_the_nearest_hit_changes_nothing():
    person = np.array([[1.0, 0.0, 0.2]])
    glass = ClutterLayout(glass=[[2.0, -1.0, 2.0, 1.0]])
    scan = simulate_scan([0.0, 0.0, 0.0], person, [5], Obstacles(), t=0.0, cfg=CFG, clutter=glass)
    assert scan.hit_agent[FORWARD] == 5 and scan.ranges[FORWARD] == pytest.approx(0.8)


# --- defaults are the old simulator, bit for bit ----------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("use_rng", [False, True], ids=["exact", "noisy"])
def test_defaults_are_bit_identical_to_the_old_simulator(seed, use_rng):
    circles, owner, walls = _random_scene(seed)
    pose = np.array([0.3, -0.2, 0.4 * seed])
    rng_new = np.random.default_rng(seed) if use_rng else None
    rng_old = np.random.default_rng(seed) if use_rng else None
    new = simulate_scan(pose, circles, owner, walls, t=1.0, cfg=CFG, rng=rng_new)
    old = _old_simulate_scan(pose, circles, owner, walls, t=1.0, cfg=CFG, rng=rng_old)
    assert new.ranges.tobytes() == old.ranges.tobytes()
    np.testing.assert_array_equal(new.hit_agent, old.hit_agent)
    if use_rng:  # the same number of draws: the streams continue identically
        assert rng_new.random() == rng_old.random()
    # An empty layout changes nothing either.
    rng_empty = np.random.default_rng(seed) if use_rng else None
    empty = simulate_scan(pose, circles, owner, walls, t=1.0, cfg=CFG, rng=rng_empty, clutter=ClutterLayout())
    assert empty.ranges.tobytes() == old.ranges.tobytes()


def test_default_toml_keeps_the_realism_off(repo_root):
    s = load_config(repo_root / "configs" / "default.toml").sensing
    assert (s.clutter_per_100m2, s.range_noise_per_m, s.mixed_pixel_prob, s.grazing_dropout_deg,
            s.range_resolution_m, s.drop_out_of_range) == (0.0, 0.0, 0.0, 90.0, 0.0, False)


def test_realistic_preset_loads_and_turns_the_realism_on(repo_root):
    s = load_config(repo_root / "configs" / "realistic.toml").sensing
    assert s.clutter_per_100m2 > 0 and s.range_noise_per_m > 0 and s.mixed_pixel_prob > 0
    assert s.range_noise_std_m < CFG.range_noise_std_m and s.dropout_prob < CFG.dropout_prob
    assert s.n_rays == CFG.n_rays  # the ray layout is left to the user's scanner


# --- sensor realism ---------------------------------------------------------------------------

def test_mixed_pixels_lie_between_foreground_and_background():
    wall = Obstacles(np.array([[[5.0, -5.0], [5.0, 5.0]]]))
    box = np.array([[2.0, 0.0, 0.3]])  # foreground post at 1.7-2 m, wall behind at >= 5 m
    exact = simulate_scan([0.0, 0.0, 0.0], box, [-1], wall, t=0.0, cfg=EXACT, rng=np.random.default_rng(0))
    cfg = replace(EXACT, mixed_pixel_prob=1.0)
    scan = simulate_scan([0.0, 0.0, 0.0], box, [-1], wall, t=0.0, cfg=cfg, rng=np.random.default_rng(0))
    on_post = np.flatnonzero(exact.ranges < 2.5)
    edges = [on_post[0] - 1, on_post[-1] + 1]  # the background rays beside the post
    for e in edges:
        fg = exact.ranges[on_post[0] if e < on_post[0] else on_post[-1]]
        assert fg < scan.ranges[e] < exact.ranges[e]
    others = np.setdiff1d(np.arange(len(exact.ranges)), edges)
    np.testing.assert_array_equal(scan.ranges[others], exact.ranges[others])  # the post keeps its points
    off = simulate_scan([0.0, 0.0, 0.0], box, [-1], wall, t=0.0, cfg=replace(EXACT, mixed_pixel_prob=0.0),
                        rng=np.random.default_rng(0))
    np.testing.assert_array_equal(off.ranges, exact.ranges)


def test_mixed_pixel_probability_is_the_share_of_edges_that_mix():
    wall = Obstacles(np.array([[[5.0, -5.0], [5.0, 5.0]]]))
    cfg = replace(EXACT, mixed_pixel_prob=0.3)
    rng = np.random.default_rng(4)
    exact = simulate_scan([0.0, 0.0, 0.0], [[2.0, 0.0, 0.3]], [-1], wall, t=0.0, cfg=EXACT)
    on_post = np.flatnonzero(exact.ranges < 2.5)
    edges = [on_post[0] - 1, on_post[-1] + 1]
    mixed = [simulate_scan([0.0, 0.0, 0.0], [[2.0, 0.0, 0.3]], [-1], wall, t=0.0, cfg=cfg, rng=rng).ranges[edges]
             < exact.ranges[edges] for _ in range(400)]
    assert np.mean(mixed) == pytest.approx(0.3, abs=0.04)  # 800 edges, sd 0.016


def test_range_noise_grows_with_range():
    # Two walls facing the sensor: 1 m ahead, 10 m behind.
    walls = Obstacles(np.array([[[1.0, -20.0], [1.0, 20.0]], [[-10.0, -20.0], [-10.0, 20.0]]]))
    cfg = replace(CFG, range_max_m=30.0, dropout_prob=0.0, range_noise_std_m=0.001, range_noise_per_m=0.002)
    exact = simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], walls, t=0.0, cfg=cfg).ranges
    rng = np.random.default_rng(0)
    noisy = np.array([simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], walls, t=0.0, cfg=cfg, rng=rng).ranges
                      for _ in range(40)])
    near = np.abs(exact - 1.0) < 0.02  # rays within ~11 deg of straight ahead: r in [1, 1.02]
    far = np.abs(exact - 10.0) < 0.2  # r in [10, 10.2] straight behind
    assert near.sum() > 20 and far.sum() > 20
    err = noisy[:, near | far] - exact[near | far]
    near, far = near[near | far], far[near | far]
    assert err[:, near].std() == pytest.approx(0.001 + 0.002 * 1.01, rel=0.1)
    assert err[:, far].std() == pytest.approx(0.001 + 0.002 * 10.1, rel=0.1)


def _wall_returns(cfg, n_scans=300, seed=0):
    """A long wall y = 1: the ray at bearing phi meets it at incidence 90 - phi (deg)."""
    wall = Obstacles(np.array([[[-100.0, 1.0], [100.0, 1.0]]]))
    rng = np.random.default_rng(seed)
    scans = np.array([simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], wall, t=0.0, cfg=cfg, rng=rng).ranges
                      for _ in range(n_scans)])
    angles = simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], wall, t=0.0, cfg=cfg).angles
    at = {inc: int(np.argmin(np.abs(angles - np.deg2rad(90.0 - inc)))) for inc in (0.0, 85.0)}
    return {inc: float(np.mean(np.isinf(scans[:, k]))) for inc, k in at.items()}


def test_grazing_dropouts_at_85_deg_and_not_head_on():
    cfg = replace(EXACT, range_max_m=30.0, grazing_dropout_deg=60.0)
    lost = _wall_returns(cfg)
    expected = 1.0 - np.cos(np.deg2rad(85.0)) / np.cos(np.deg2rad(60.0))  # 0.826
    assert lost[0.0] == 0.0
    assert lost[85.0] == pytest.approx(expected, abs=0.07)
    assert _wall_returns(replace(cfg, grazing_dropout_deg=90.0)) == {0.0: 0.0, 85.0: 0.0}


def test_grazing_dropout_prob_ramp():
    c = np.cos(np.deg2rad([0.0, 50.0, 60.0, 75.0, 90.0]))
    np.testing.assert_allclose(grazing_dropout_prob(c, 60.0), [0, 0, 0, 1 - c[3] / c[2], 1], atol=1e-12)
    np.testing.assert_array_equal(grazing_dropout_prob(c, 90.0), 0.0)


def test_driver_range_limits_and_resolution():
    wall = Obstacles(np.array([[[7.99, -1.0], [7.99, 1.0]]]))  # just inside the 8 m range
    cfg = replace(CFG, dropout_prob=0.0, range_noise_std_m=0.02, drop_out_of_range=True, range_resolution_m=0.001)
    on_wall = np.isfinite(simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], wall, t=0.0, cfg=cfg).ranges)

    def noisy(c):
        rng = np.random.default_rng(1)
        return np.array([simulate_scan([0.0, 0.0, 0.0], np.zeros((0, 3)), [], wall, t=0.0, cfg=c, rng=rng).ranges
                         for _ in range(50)])[:, on_wall]

    r = noisy(cfg)
    fin = r[np.isfinite(r)]
    assert np.all(fin <= cfg.range_max_m)
    assert 0.1 < np.mean(np.isinf(r)) < 0.9  # the readings that noise pushed beyond 8 m are no return
    np.testing.assert_allclose(fin * 1000.0, np.round(fin * 1000.0), atol=1e-6)  # whole millimetres
    old = noisy(replace(cfg, drop_out_of_range=False, range_resolution_m=0.0))
    assert np.all(np.isfinite(old)) and np.any(old > cfg.range_max_m)  # the old behaviour keeps them


@pytest.mark.parametrize("fov,step,rmax", [(180.0, 0.25, 4.0), (180.0, 1.0, 30.0), (270.0, 0.25, 30.0),
                                           (270.0, 0.5, 11.0), (270.0, 1.0, 4.0), (360.0, 0.25, 11.0),
                                           (360.0, 1.0, 30.0)],
                         ids=lambda v: f"{v:g}")
def test_common_scanner_geometries(fov, step, rmax):
    cfg = replace(CFG, fov_deg=fov, n_rays=int(round(fov / step)), range_max_m=rmax)
    circles, owner, walls = _random_scene(7)
    clutter = ClutterLayout(circles=[[1.5, 1.0, 0.02]], segments=[[-2.0, 2.0, -2.0, 2.5]])
    pose = np.array([0.3, -0.2, 1.0])
    scan = simulate_scan(pose, circles, owner, walls, t=0.0, cfg=cfg, clutter=clutter)
    assert scan.angles[0] == pytest.approx(-np.deg2rad(fov) / 2)
    assert np.diff(scan.angles) == pytest.approx(np.full(cfg.n_rays - 1, np.deg2rad(step)))
    # Brute force: every ray against every circle and segment.
    all_c = np.vstack([circles, clutter.circles])
    all_o = np.r_[owner, -1]
    segs = np.vstack([walls.segments, clutter.segment_pairs()])
    ref = np.full(cfg.n_rays, np.inf)
    who = np.full(cfg.n_rays, -1)
    for i, a in enumerate(scan.angles + pose[2]):
        u = np.array([np.cos(a), np.sin(a)])
        d = pose[:2] - all_c[:, :2]
        b, c = d @ u, np.sum(d * d, axis=1) - all_c[:, 2] ** 2
        disc = b * b - c
        s = np.where((disc >= 0) & (c > 0), -b - np.sqrt(np.maximum(disc, 0)), np.inf)
        s = np.where(s >= 0, s, np.inf)
        w = ray_segment_hit(pose[:2], u[None], segs)[0]
        k = int(np.argmin(s))
        best, agent = (s[k], all_o[k]) if s[k] <= w.min() else (w.min(), -1)
        if cfg.range_min_m <= best <= rmax:
            ref[i], who[i] = best, agent
    np.testing.assert_array_equal(np.isfinite(scan.ranges), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(scan.ranges[fin], ref[fin], atol=1e-9)
    np.testing.assert_array_equal(scan.hit_agent, who)
    assert np.all(scan.ranges[fin] <= rmax)


# --- the layout -------------------------------------------------------------------------------

def test_layout_keeps_clear_of_every_trajectory_point_and_inside_the_scene():
    traj, walls = _room_table()
    cfg = replace(CFG, clutter_per_100m2=40.0)
    layout = clutter_layout(traj, walls, cfg=cfg, rng=np.random.default_rng(3))
    assert len(layout.kinds) >= 10 and {"furniture", "door_frame"} <= set(layout.kinds)
    assert len(layout.circles) and len(layout.segments)
    pts = traj.pos
    for x, y, r in layout.circles:
        assert np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y)) - r >= cfg.clutter_clearance_m
    for seg in np.vstack([layout.segments, layout.glass]):
        assert np.min(_point_segment_distance(pts, seg)) >= cfg.clutter_clearance_m
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    every = np.vstack([layout.circles[:, :2], layout.segments.reshape(-1, 2), layout.glass.reshape(-1, 2)])
    assert np.all((every >= lo - 1e-9) & (every <= hi + 1e-9))
    # Door frames stand on a wall, pointing into the room.
    for x1, y1, x2, y2 in layout.segments:
        assert abs(abs(y1) - 3.4) < 1e-9 or abs(abs(x1) - 5.5) < 1e-9
        assert abs(x2) <= 5.5 and abs(y2) <= 3.4


def test_layout_is_seeded_and_off_at_zero_density():
    traj, walls = _room_table()
    cfg = replace(CFG, clutter_per_100m2=20.0)
    a = clutter_layout(traj, walls, cfg=cfg, rng=np.random.default_rng(5))
    b = clutter_layout(traj, walls, cfg=cfg, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.circles, b.circles)
    assert a.kinds == b.kinds
    empty = clutter_layout(traj, walls, cfg=CFG, rng=np.random.default_rng(5))
    assert empty.kinds == () and empty.circles.shape == (0, 3)


def test_layout_without_walls_has_no_door_frames_and_no_hidden_objects():
    traj, _ = _room_table()
    layout = clutter_layout(traj, Obstacles(), cfg=replace(CFG, clutter_per_100m2=40.0), rng=np.random.default_rng(2))
    assert len(layout.kinds) > 0 and "door_frame" not in layout.kinds and len(layout.segments) == 0


def test_nothing_is_placed_behind_a_wall():
    traj, walls = _room_table()
    # A closed store room in the quadrant nobody walks through: free floor, but seen by nobody.
    x0, x1, y0, y1 = 1.5, 4.5, -3.0, -0.8
    room = np.array([[[x0, y0], [x1, y0]], [[x1, y0], [x1, y1]], [[x1, y1], [x0, y1]], [[x0, y1], [x0, y0]]])
    cfg = replace(CFG, clutter_per_100m2=80.0)
    layout = clutter_layout(traj, Obstacles(np.vstack([walls.segments, room])), cfg=cfg, rng=np.random.default_rng(1))
    inside = lambda p: (p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1)  # noqa: E731
    assert len(layout.circles) > 20 and not np.any(inside(layout.circles[:, :2]))
    # Without the store room's walls the same floor is used.
    open_plan = clutter_layout(traj, walls, cfg=cfg, rng=np.random.default_rng(1))
    assert np.any(inside(open_plan.circles[:, :2]))


# --- scan_frames ------------------------------------------------------------------------------

def test_scan_frames_casts_clutter_without_touching_the_noise_stream():
    traj, walls = _room_table()
    cfg = replace(CFG, clutter_per_100m2=40.0)
    rng_off, rng_on = np.random.default_rng(9), np.random.default_rng(9)
    off = [f.scan for f in scan_frames(traj, walls, 1, cfg=CFG, rng=rng_off)]
    on = [f.scan for f in scan_frames(traj, walls, 1, cfg=cfg, rng=rng_on)]
    assert rng_off.random() == rng_on.random()  # same draws, in the same order
    n_changed = 0
    for a, b in zip(off, on):
        c = np.flatnonzero(a.ranges != b.ranges)
        n_changed += len(c)
        # Same noise: a changed ray hit clutter first (nearer, nobody) or glass (no return).
        assert np.all(b.hit_agent[c] == -1)
        assert np.all(np.isinf(b.ranges[c]) | (b.ranges[c] < a.ranges[c]))
    assert n_changed > 0
    # The layout is drawn from a child spawned off rng: passing that layout explicitly is the same.
    layout = clutter_layout(traj, walls, cfg=cfg, rng=np.random.default_rng(9).spawn(1)[0])
    again = [f.scan for f in scan_frames(traj, walls, 1, cfg=CFG, rng=np.random.default_rng(9), clutter=layout)]
    for a, b in zip(on, again):
        assert a.ranges.tobytes() == b.ranges.tobytes()
