"""The DR-SPAAM-style learned detector: model, shipped checkpoint, bad input, training data."""
import dataclasses

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from socialfg.config import Config, DetectionConfig, SensingConfig  # noqa: E402
from socialfg.data import load_scene  # noqa: E402
from socialfg.detection.learned import (  # noqa: E402
    CHECKPOINT_FORMAT,
    DEFAULT_CHECKPOINT,
    DrSpaamNet,
    LearnedDetector,
    attend_memory,
    cluster_votes,
    load_checkpoint,
)
from socialfg.detection.training import generate_training_data, save_checkpoint, train_detector  # noqa: E402
from socialfg.errors import InputError, ShapeError  # noqa: E402
from socialfg.sensing import body_circles, simulate_scan  # noqa: E402
from socialfg.types import Obstacles, Scan  # noqa: E402

SENSING = SensingConfig()


def person_scan(pos=((3.0, 0.0),), *, wall_x=None, heading=0.0) -> Scan:
    """A scan of people standing still (legs across their heading) from the origin, facing +x."""
    p = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    circles, owner = body_circles(p, np.zeros_like(p), np.full(len(p), heading), np.arange(len(p)), 0.0,
                                  cfg=SENSING)
    obstacles = Obstacles()
    if wall_x is not None:
        obstacles = Obstacles(np.array([[[wall_x, -5.0], [wall_x, 5.0]]]))
    return simulate_scan(np.zeros(3), circles, owner, obstacles, t=0.0, cfg=SENSING)


@pytest.fixture(scope="module")
def detector() -> LearnedDetector:
    return LearnedDetector(DetectionConfig())


def test_network_output_shapes():
    net = DrSpaamNet(48, channels=(8, 16), convs_per_block=2)
    net.init_weights(torch.Generator().manual_seed(0))
    net.eval()
    logit, offset = net(torch.zeros(5, 48))
    assert logit.shape == (5,) and offset.shape == (5, 2)
    assert net.features(torch.zeros(3, 48)).shape == (3, net.feature_dim) and net.feature_dim == 16


def test_init_is_seeded_by_the_generator():
    a, b = DrSpaamNet(48), DrSpaamNet(48)
    a.init_weights(torch.Generator().manual_seed(3))
    b.init_weights(torch.Generator().manual_seed(3))
    for (_, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(x, y)


def test_shipped_checkpoint_loads(detector):
    payload = load_checkpoint(DEFAULT_CHECKPOINT)
    assert payload["format"] == CHECKPOINT_FORMAT
    assert payload["config"]["cutout_points"] == DetectionConfig().cutout_points
    assert 0.0 < detector.sigma_m < 0.5
    assert DEFAULT_CHECKPOINT.stat().st_size < 5e6


@pytest.mark.parametrize("wall_x", [None, 5.0], ids=["open", "wall-behind"])
def test_finds_one_person_three_metres_ahead(detector, wall_x):
    det = detector.detect(person_scan(wall_x=wall_x))
    strong = det.score >= DetectionConfig().score_threshold
    assert strong.sum() == 1
    assert np.linalg.norm(det.pos[strong][0] - [3.0, 0.0]) < 0.15
    assert np.all(det.track_id == -1) and np.all(det.vel == 0.0)
    np.testing.assert_allclose(det.cov[0], np.eye(2) * detector.sigma_m**2)


def test_world_frame_follows_the_pose(detector):
    scan = person_scan()
    moved = Scan(scan.t, np.array([1.0, 2.0, np.pi / 2]), scan.angles, scan.ranges, scan.hit_agent)
    a, b = detector.detect(scan), detector.detect(moved)
    # robot at (1, 2) facing +y: (3, 0) in its frame is (1, 5) in the world
    np.testing.assert_allclose(b.pos, np.column_stack([1.0 - a.pos[:, 1], 2.0 + a.pos[:, 0]]), atol=1e-9)


def test_deterministic_and_ignores_hit_agent(detector):
    scan = person_scan(((3.0, 0.0), (2.0, 1.5), (4.0, -2.0)), wall_x=6.0)
    scrambled = Scan(scan.t, scan.pose, scan.angles, scan.ranges,
                     np.random.default_rng(0).integers(-1, 50, len(scan.angles)))
    a, b = detector.detect(scan), detector.detect(scrambled)
    c = LearnedDetector(DetectionConfig()).detect(scan)
    for x in (b, c):
        np.testing.assert_array_equal(a.pos, x.pos)
        np.testing.assert_array_equal(a.score, x.score)


def test_nan_and_negative_ranges_raise(detector):
    scan = person_scan()
    for bad in (np.nan, -1.0, -np.inf):
        r = scan.ranges.copy()
        r[10] = bad
        with pytest.raises(ShapeError):
            detector.detect(Scan(scan.t, scan.pose, scan.angles, r, scan.hit_agent))


def test_empty_scan_gives_no_detection(detector):
    scan = person_scan(np.zeros((0, 2)))
    assert len(detector.detect(scan)) == 0


def test_memory_option_runs_and_resets():
    d = LearnedDetector(dataclasses.replace(DetectionConfig(), use_memory=True))
    scan = person_scan(wall_x=5.0)
    first = d.detect(scan)
    d.detect(scan)
    d.reset()
    again = d.detect(scan)
    np.testing.assert_array_equal(first.pos, again.pos)
    strong = again.score >= 0.5
    assert strong.sum() == 1 and np.linalg.norm(again.pos[strong][0] - [3.0, 0.0]) < 0.15


def test_attend_memory_known_answers():
    feat = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    prev = torch.zeros(10, 2)
    prev[3] = torch.tensor([3.0, 0.0])
    valid = np.zeros(10, dtype=bool)
    valid[3] = True
    out = attend_memory(feat, np.array([2, 8]), prev, valid, k=1, alpha=0.25)
    # point at ray 2 sees only ray 3 of the template; the point at ray 8 has no neighbour
    np.testing.assert_allclose(out.numpy(), [[0.25 * 1 + 0.75 * 3, 0.0], [0.0, 1.0]])
    assert torch.equal(attend_memory(feat, np.array([2, 8]), prev, valid, k=1, alpha=1.0), feat)


def test_cluster_votes_known_answer():
    centres = np.array([[0.0, 0.0], [0.1, 0.0], [2.0, 0.0], [5.0, 5.0]])
    prob = np.array([0.9, 0.3, 0.8, 0.4])
    pos, score, n = cluster_votes(centres, prob, radius_m=0.3)
    np.testing.assert_allclose(pos, [[0.025, 0.0], [2.0, 0.0], [5.0, 5.0]])
    np.testing.assert_allclose(score, [0.6, 0.8, 0.4])
    np.testing.assert_array_equal(n, [2, 1, 1])


def test_bad_checkpoints_raise_input_error(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(InputError, match="nope.pt"):
        LearnedDetector(DetectionConfig(), checkpoint=missing)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(np.random.default_rng(0).bytes(1000))
    with pytest.raises(InputError, match="junk.pt"):
        LearnedDetector(DetectionConfig(), checkpoint=junk)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(InputError, match="not a socialfg"):
        LearnedDetector(DetectionConfig(), checkpoint=foreign)
    good = load_checkpoint(DEFAULT_CHECKPOINT)
    shapes = dict(good, state_dict={k: torch.zeros(2, 2) for k in good["state_dict"]})
    wrong = tmp_path / "wrong_shapes.pt"
    save_checkpoint(shapes, wrong)
    with pytest.raises(InputError, match="wrong_shapes.pt.*do not match"):
        LearnedDetector(DetectionConfig(), checkpoint=wrong)
    with pytest.raises(InputError, match="cutout_points"):
        LearnedDetector(dataclasses.replace(DetectionConfig(), cutout_points=32))
    cfg = dataclasses.replace(DetectionConfig(), checkpoint=str(wrong))
    with pytest.raises(InputError, match="wrong_shapes.pt"):
        LearnedDetector(cfg)


@pytest.fixture(scope="module")
def zara(request):
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "data/raw/UCY/zara01/annotation.vsp"
    if not path.exists():
        pytest.skip("zara01 not bundled")
    return load_scene(path)


def test_training_data_labels_and_offsets(zara):
    cfg = Config()
    cut, label, offset, meta = generate_training_data([zara], cfg=cfg, n_scans=6, rng=np.random.default_rng(0))
    assert cut.shape == (len(label), cfg.detection.cutout_points) and cut.dtype == np.float32
    assert offset.shape == (len(label), 2) and label.dtype == bool
    assert len(meta["scene"]) == 6 and meta["scan_index"].shape == label.shape
    assert 0 < label.sum() < len(label)
    # a leg point is ~0.1-0.3 m from the person's centre; the centre lies behind the leg surface
    dist = np.hypot(offset[label, 0], offset[label, 1])
    assert np.all(dist < 0.5) and np.median(offset[label, 0]) > 0.0
    np.testing.assert_array_equal(offset[~label], 0.0)


def test_train_detector_is_seeded(zara, tmp_path):
    cfg = Config()
    cfg = dataclasses.replace(cfg, detection=dataclasses.replace(cfg.detection, train_scans=8, train_epochs=1,
                                                                 train_batch=256))
    runs = [train_detector([zara], cfg=cfg, rng=np.random.default_rng(1), channels=(4, 8)) for _ in range(2)]
    (p1, h1), (p2, h2) = runs
    assert h1 == h2 and len(h1) == 1 and "val_loss" in h1[0]
    for k in p1["state_dict"]:
        assert torch.equal(p1["state_dict"][k], p2["state_dict"][k])
    path = tmp_path / "tiny.pt"
    save_checkpoint(p1, path)
    det = LearnedDetector(DetectionConfig(), checkpoint=path)
    assert det.net.channels == (4, 8)


@pytest.mark.parametrize("support", [0.0, 3.0])
def test_cluster_votes_compiled_equals_numpy(support):
    """The compiled greedy clustering gives the numpy loop's clusters (positions to rounding) on
    dense random votes with exact ties in probability."""
    rng = np.random.default_rng(3)
    centres = rng.uniform(-4, 4, (600, 2))
    prob = np.round(rng.uniform(0.01, 1, 600), 2)  # many equal probabilities: the stable order matters
    a = cluster_votes(centres, prob, radius_m=0.2, support_votes=support)
    b = cluster_votes(centres, prob, radius_m=0.2, support_votes=support, compiled=False)
    assert len(a[0]) == len(b[0]) > 100
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-12)
    np.testing.assert_array_equal(a[2], b[2])


def test_followers_see_their_pedestrian_close_ahead(zara):
    """A follower (detection.train_follow_fraction) scans its pedestrian from 0.3-1.0 s behind: on
    zara01 the nearest person is within 1.5 m in most of its scans, far closer than when the robot
    replaces that pedestrian; the training data then holds those people's points."""
    from socialfg.data import training_part
    from socialfg.detection.training import inside_a_body
    from socialfg.sensing import robot_path, scan_frames
    from socialfg.sensing.robot import lagged_path

    cfg = Config()
    train = training_part(zara.trajectories, cfg.data)
    rid = int(np.bincount(train.agent_id).argmax())  # the longest-observed pedestrian
    frames = train.frame[train.agent_id == rid][::4]
    path = lagged_path(robot_path(train, rid, cfg=cfg.sensing), 0.6)
    near, replaced = [], []
    for sf in scan_frames(train, zara.obstacles, -1, cfg=cfg.sensing, rng=np.random.default_rng(0), frames=frames,
                          path=path):
        assert rid in sf.gt_id  # the pedestrian stays in the crowd
        if not inside_a_body(sf):
            near.append(np.linalg.norm(sf.gt_pos[sf.gt_id == rid][0] - sf.scan.pose[:2]))
    for sf in scan_frames(train, zara.obstacles, rid, cfg=cfg.sensing, rng=np.random.default_rng(0), frames=frames):
        if len(sf.gt_pos):
            replaced.append(np.min(np.linalg.norm(sf.gt_pos - sf.scan.pose[:2], axis=1)))
    assert len(near) >= 10 and np.median(near) < 1.5 and np.median(near) < 0.5 * np.median(replaced)
    follow = dataclasses.replace(cfg, detection=dataclasses.replace(cfg.detection, train_follow_fraction=1.0))
    cut, label, offset, meta = generate_training_data([zara], cfg=follow, n_scans=6, rng=np.random.default_rng(0))
    assert len(meta["scene"]) == 6 and 0 < label.sum() < len(label)
