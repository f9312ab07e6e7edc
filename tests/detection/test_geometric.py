"""Tests for socialfg.detection.geometric and the shared NMS: hand-placed legs and walls."""
import dataclasses

import numpy as np
import pytest

from socialfg.config import DetectionConfig, SensingConfig
from socialfg.detection.base import Detector, nms
from socialfg.detection.geometric import POS_SIGMA_M, GeometricDetector, segment_scan
from socialfg.sensing import body_circles, scan_angles, simulate_scan
from socialfg.types import Obstacles, Scan

SENSING = SensingConfig()
CFG = DetectionConfig()


def _scene_scan(pos, heading, *, vel=None, t=0.0, obstacles=Obstacles(), pose=(0.0, 0.0, 0.0)) -> Scan:
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    vel = np.zeros_like(pos) if vel is None else np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    circles, owner = body_circles(pos, vel, np.asarray(heading, dtype=np.float64).reshape(-1),
                                  np.arange(len(pos)), t, cfg=SENSING)
    return simulate_scan(np.asarray(pose), circles, owner, obstacles, t=t, cfg=SENSING)


@pytest.fixture
def detector() -> GeometricDetector:
    return GeometricDetector(CFG)


def test_implements_protocol(detector):
    def use(d: Detector) -> int:
        d.reset()
        return len(d.detect(_scene_scan([[3.0, 0.0]], [np.pi])))

    assert use(detector) == 1


@pytest.mark.parametrize(
    "heading",
    [np.pi, np.pi / 2, 3 * np.pi / 4],
    ids=["facing-legs-side-by-side", "sideways-one-leg-hides-the-other", "oblique"],
)
def test_one_person_at_3m(detector, heading):
    det = detector.detect(_scene_scan([[3.0, 0.0]], [heading]))
    assert len(det) == 1
    assert np.linalg.norm(det.pos[0] - [3.0, 0.0]) < 0.1
    assert 0.0 <= det.score[0] <= 1.0


def test_pair_outscores_lone_leg(detector):
    pair = detector.detect(_scene_scan([[3.0, 0.0]], [np.pi]))
    leg = np.array([[3.0, 0.125, SENSING.leg_radius_m]])
    single = detector.detect(simulate_scan(np.zeros(3), leg, np.array([0]), Obstacles(), t=0.0, cfg=SENSING))
    assert len(pair) == 1 and len(single) == 1
    assert single.score[0] < pair.score[0]
    # The lone leg's person is placed behind the leg along the ray (LONE_LEG_OFFSET_M).
    ray = np.array([3.0, 0.125]) / np.hypot(3.0, 0.125)
    assert np.dot(single.pos[0] - leg[0, :2], ray) > 0.05


def test_two_people_far_apart(detector):
    truth = np.array([[3.0, 0.0], [-2.0, 3.0]])
    det = detector.detect(_scene_scan(truth, [np.pi, -np.pi / 4]))
    assert len(det) == 2
    d = np.linalg.norm(det.pos[:, None] - truth[None], axis=2)
    assert np.all(d.min(axis=0) < 0.1)


def test_person_straddling_the_first_ray(detector):
    # The first and last rays point backwards (-pi, pi - step): the segment wraps around the array.
    # Walking sideways, the near leg (on the backward ray) hides the far one. y = +0.02: the
    # simulator misses the last rays for circles at bearings just past -pi (reported to the lead).
    truth = np.array([-3.0, 0.02])
    scan = _scene_scan([truth], [np.pi / 2])
    assert np.isfinite(scan.ranges[0]) and np.isfinite(scan.ranges[-1])
    det = detector.detect(scan)
    assert len(det) == 1
    assert np.linalg.norm(det.pos[0] - truth) < 0.1


def test_walking_people_with_gait_swing(detector):
    truth = np.array([[2.5, 1.0], [-1.0, -3.5], [4.0, -2.0]])
    vel = np.array([[0.0, 1.3], [1.3, 0.0], [-1.0, 0.8]])
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    for t in np.linspace(0.0, 1.0, 6):
        det = detector.detect(_scene_scan(truth, heading, vel=vel, t=t))
        assert len(det) == 3
        d = np.linalg.norm(det.pos[:, None] - truth[None], axis=2)
        assert np.all(d.min(axis=0) < 0.2)


def test_wall_gives_no_detection(detector):
    walls = Obstacles(np.array([[[2.0, -3.0], [2.0, 3.0]], [[-4.0, -2.0], [4.0, -2.0]]]))
    assert len(detector.detect(_scene_scan(np.zeros((0, 2)), np.zeros(0), obstacles=walls))) == 0


def test_person_in_front_of_a_wall(detector):
    walls = Obstacles(np.array([[[4.0, -3.0], [4.0, 3.0]]]))
    det = detector.detect(_scene_scan([[3.0, 0.0]], [np.pi], obstacles=walls))
    # The person is found first; the two-ray wall sliver seen between the legs looks like a far
    # lone leg (a known failure of geometric leg detectors) and scores below the tracking threshold.
    assert np.linalg.norm(det.pos[0] - [3.0, 0.0]) < 0.1
    assert np.sum(det.score >= CFG.score_threshold) == 1


def test_empty_scan(detector):
    det = detector.detect(_scene_scan(np.zeros((0, 2)), np.zeros(0)))
    assert len(det) == 0 and det.pos.shape == (0, 2) and det.cov.shape == (0, 2, 2)


def test_output_contract(detector):
    det = detector.detect(_scene_scan([[3.0, 0.0], [-2.0, 3.0]], [np.pi, 0.0], pose=(1.0, -2.0, 0.7)))
    assert len(det) == 2
    np.testing.assert_array_equal(det.vel, 0.0)
    np.testing.assert_array_equal(det.track_id, -1)
    np.testing.assert_allclose(det.cov, np.broadcast_to(POS_SIGMA_M**2 * np.eye(2), (2, 2, 2)))
    assert np.all((det.score >= 0) & (det.score <= 1))
    assert np.all(np.diff(det.score) <= 0)


def test_world_frame_with_a_moved_robot(detector):
    # Same relative geometry, robot moved and turned: the detection moves with the world.
    pose = np.array([5.0, -1.0, 2.0])
    truth = pose[:2] + 3.0 * np.array([np.cos(2.3), np.sin(2.3)])
    det = detector.detect(_scene_scan([truth], [2.3 + np.pi], pose=tuple(pose)))
    assert len(det) == 1
    assert np.linalg.norm(det.pos[0] - truth) < 0.1


def test_deterministic_and_blind_to_hit_agent(detector):
    rng = np.random.default_rng(3)
    truth = np.array([[2.5, 1.0], [-1.0, -3.5], [4.0, -2.0]])
    circles, owner = body_circles(truth, np.zeros((3, 2)), np.array([0.0, 1.0, 2.0]), np.arange(3), 0.0, cfg=SENSING)
    noisy = dataclasses.replace(SENSING, range_noise_std_m=0.01, dropout_prob=0.01)
    scan = simulate_scan(np.zeros(3), circles, owner, Obstacles(), t=0.0, cfg=noisy, rng=rng)
    a, b = detector.detect(scan), detector.detect(scan)
    scrambled = Scan(scan.t, scan.pose, scan.angles, scan.ranges, rng.integers(-1, 50, len(scan.ranges)))
    c = detector.detect(scrambled)
    for other in (b, c):
        np.testing.assert_array_equal(a.pos, other.pos)
        np.testing.assert_array_equal(a.score, other.score)


def test_segment_scan_known_answer():
    angles = scan_angles(dataclasses.replace(SENSING, n_rays=12))
    ranges = np.array([np.inf, 2.0, 2.05, 3.0, 3.02, np.inf, 1.0, np.inf, 5.0, 5.1, 5.5, np.inf])
    scan = Scan(0.0, np.zeros(3), angles, ranges, np.full(12, -1))
    ray, label, counts = segment_scan(scan, jump_base_m=0.1, jump_rel=0.03)
    # Thresholds: 2.0 -> 0.16 (0.05 joins), 2.05 -> 3.0 breaks, 5.0 -> 0.25 (0.1 joins, 0.4 breaks).
    np.testing.assert_array_equal(ray, [1, 2, 3, 4, 6, 8, 9, 10])
    np.testing.assert_array_equal(counts, [2, 2, 1, 2, 1])
    np.testing.assert_array_equal(label, [0, 0, 1, 1, 2, 3, 3, 4])


def test_segment_scan_wraps_a_full_turn():
    angles = scan_angles(dataclasses.replace(SENSING, n_rays=8))
    ranges = np.array([2.0, 2.01, np.inf, 4.0, np.inf, np.inf, 2.0, 2.02])
    scan = Scan(0.0, np.zeros(3), angles, ranges, np.full(8, -1))
    ray, label, counts = segment_scan(scan, jump_base_m=0.1, jump_rel=0.03)
    np.testing.assert_array_equal(ray, [3, 6, 7, 0, 1])
    np.testing.assert_array_equal(counts, [1, 4])


def test_segment_scan_no_wrap_for_partial_fan():
    cfg = dataclasses.replace(SENSING, n_rays=8, fov_deg=180.0)
    ranges = np.array([2.0, 2.01, np.inf, 4.0, np.inf, np.inf, 2.0, 2.02])
    scan = Scan(0.0, np.zeros(3), scan_angles(cfg), ranges, np.full(8, -1))
    _, _, counts = segment_scan(scan, jump_base_m=0.1, jump_rel=0.03)
    np.testing.assert_array_equal(counts, [2, 1, 2])


def test_nms_known_answer():
    pos = np.array([[0.0, 0.0], [0.3, 0.0], [0.8, 0.0], [5.0, 5.0]])
    score = np.array([0.5, 0.9, 0.6, 0.1])
    # 1 (0.9) suppresses 0 (0.3 m away); 2 is 0.5 m from 1: not suppressed at radius 0.5 (strict).
    np.testing.assert_array_equal(nms(pos, score, radius_m=0.5), [1, 2, 3])
    np.testing.assert_array_equal(nms(pos, score, radius_m=0.6), [1, 3])
    assert nms(np.zeros((0, 2)), np.zeros(0), radius_m=0.5).shape == (0,)


@pytest.mark.slow
def test_hermes_average_precision(repo_root, record_property):
    """Geometric detector on 50 simulated scans of a HERMES test-split robot (1 cm noise, 1 % dropout).

    Measured (robot 162, 50 frames 2 apart): AP 0.3 m = 0.73, AP 0.5 m = 0.81, peak F1 = 0.86.
    """
    from socialfg.config import Config
    from socialfg.data import load_scene, temporal_split
    from socialfg.detection.metrics import detection_scores
    from socialfg.simulation import robot_frames

    path = repo_root / "data/raw/HERMES/Corridor-1D/uo-180-180-180.txt"
    if not path.is_file():
        pytest.skip(f"{path} not bundled")
    cfg = Config()
    noisy = dataclasses.replace(cfg.sensing, range_noise_std_m=0.01, dropout_prob=0.01)
    cfg = dataclasses.replace(cfg, sensing=noisy)  # oracle detector inside robot_frames: cheapest
    scene = load_scene(path, cfg=cfg.data)
    _, test = temporal_split(scene.trajectories, cfg.data.train_fraction)
    ids, counts = np.unique(test.agent_id, return_counts=True)
    robot = int(ids[counts >= 120][0])
    frames = test.frame[test.agent_id == robot][10:110:2]
    detector = GeometricDetector(cfg.detection)
    scored = []
    for obs in robot_frames(scene.trajectories, scene.obstacles, robot, cfg=cfg,
                            rng=np.random.default_rng(cfg.seed), frame_filter=frames):
        hit = obs.scan.hit_agent
        seen, n_rays = np.unique(hit[hit >= 0], return_counts=True)
        visible = np.isin(obs.gt_id, seen[n_rays >= cfg.detection.min_visible_rays])
        det = detector.detect(obs.scan)
        scored.append((det.pos, det.score, obs.gt_pos[visible]))
    assert len(scored) == 50
    scores = detection_scores(scored)
    for key, value in scores.items():
        record_property(key, value)
    assert scores["ap_0.5"] >= 0.5, scores
    assert scores["ap_0.3"] <= scores["ap_0.5"]
