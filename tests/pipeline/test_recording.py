"""Recorded robot runs end to end: export-bag -> smooth --bag equals smooth --data (round trip), a
bag in another scan geometry tracks the people it can see, and the robot side reads no truth."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from socialfg import api
from socialfg.config import load_config, merge_config
from socialfg.data import eligible_agents, load_scene, temporal_split
from socialfg.detection.learned import DEFAULT_CHECKPOINT
from socialfg.learning import learn_model

REPO = Path(__file__).resolve().parents[2]
HERMES = REPO / "data" / "raw" / "HERMES" / "Corridor-1D" / "uo-180-180-180.txt"
N_SCANS = 60


@pytest.fixture(scope="module")
def setting():
    """uo-180, an uncalibrated social model of its training split (fast), a test-split robot."""
    cfg = merge_config(load_config(), {"imputation": {"calibrate": False, "hypotheses": 2}})
    scene = load_scene(HERMES, cfg=cfg.data)
    train, test = temporal_split(scene.trajectories, cfg.data.train_fraction)
    model = learn_model(train, scene, cfg=cfg, rng=np.random.default_rng(0))
    robot = int(eligible_agents(test, min_duration_s=8.0)[0])
    return cfg, scene, model, robot


def _tracks(folder: Path) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in pq.read_table(folder / "tracks.parquet").to_pydict().items()}


def _same_tracks(a: dict, b: dict) -> None:
    assert len(a["track_id"]) > 50
    np.testing.assert_array_equal(a["scan_index"], b["scan_index"])
    np.testing.assert_array_equal(a["track_id"], b["track_id"])
    np.testing.assert_array_equal(a["state"], b["state"])
    for k in ("x", "y", "vx", "vy", "cov_xx"):
        np.testing.assert_allclose(a[k], b[k], atol=1e-6, err_msg=k)


def test_export_bag_round_trip_gives_the_same_tracks(setting, tmp_path):
    cfg, scene, model, robot = setting
    direct = api.smooth_dataset(scene, robot, model=model, cfg=cfg, out=tmp_path / "direct", animation="none",
                                max_scans=N_SCANS)
    written = api.export_bag(scene, robot, cfg=cfg, out=tmp_path / "bags", max_scans=N_SCANS)
    names = {Path(p).name for p in written}
    assert {f"robot_{robot}.bag", f"robot_{robot}_ros2", f"robot_{robot}_truth.csv"} <= names
    ref = _tracks(tmp_path / "direct")
    for bag in (f"robot_{robot}.bag", f"robot_{robot}_ros2"):
        # the same settings as --data: no background map and the simulated-scan detector (a bag's defaults
        # are the real world's: background rejection and the real-scan checkpoint)
        same = dataclasses.replace(cfg, detection=dataclasses.replace(cfg.detection, checkpoint=str(DEFAULT_CHECKPOINT)))
        s = api.smooth_bag(tmp_path / "bags" / bag, scan_topic="/scan", odom_topic="/odom", model=model, cfg=same,
                           out=tmp_path / bag, animation="none", background=False)
        assert s["scans"] == N_SCANS and s["pose_source"] == "odom"
        _same_tracks(ref, _tracks(tmp_path / bag))
    assert direct["tracking"]["fg_offline"]["idf1"] > 0.3  # scored against the crowd (sanity, not a claim)


def test_another_geometry_with_a_mounted_laser_tracks_the_visible_people(setting, tmp_path):
    """270 deg, 0.25 deg steps, 25 m, NaN = no return, laser 0.2 m ahead of base_link in /tf_static."""
    cfg, scene, model, robot = setting
    cfg = dataclasses.replace(cfg, sensing=dataclasses.replace(cfg.sensing, fov_deg=270.0, n_rays=1080,
                                                               range_max_m=25.0))
    offset = np.array([0.2, 0.0, 0.0])
    api.export_bag(scene, robot, cfg=cfg, out=tmp_path, max_scans=N_SCANS, laser_offset=offset, no_return="nan")
    s = api.smooth_bag(tmp_path / f"robot_{robot}.bag", scan_topic="/scan", use_tf=True, model=model,
                       cfg=load_config_like(cfg), out=tmp_path / "out", animation="none")
    assert s["pose_source"] == "tf" and s["geometry"]["n_rays"] == 1080
    _, truth = api.simulated_robot(scene, robot, cfg=cfg, max_scans=N_SCANS, laser_offset=offset)
    tr = _tracks(tmp_path / "out")
    found, seen, near_person, n_tracks = 0, 0, 0, 0
    for k in range(N_SCANS):
        pos = np.column_stack([tr["x"], tr["y"]])[tr["scan_index"] == k]
        gt, vis = truth.pos[k], truth.visible_frac[k]
        d = np.linalg.norm(gt[:, None] - pos[None], axis=-1) if len(pos) else np.full((len(gt), 1), np.inf)
        in_view = vis >= 0.3
        seen += int(in_view.sum())
        found += int((d[in_view].min(axis=1) <= 0.5).sum())
        n_tracks += len(pos)
        near_person += int((d.min(axis=0) <= 0.5).sum()) if len(pos) else 0
    print(f"270 deg bag: {found}/{seen} in-view people tracked, {near_person}/{n_tracks} tracks near a person")
    assert seen > 200
    assert found / seen >= 0.7, (found, seen)
    assert near_person / n_tracks >= 0.8, (near_person, n_tracks)


def load_config_like(cfg):
    """The user's config: the bag's geometry reaches the pipeline from the bag, not from here."""
    return dataclasses.replace(cfg, sensing=load_config().sensing)


def test_smooth_outputs_and_summary(setting, tmp_path):
    cfg, scene, model, robot = setting
    out = tmp_path / "o"
    s = api.smooth_dataset(scene, robot, model=model, cfg=cfg, out=out, animation="gif", max_scans=25)
    for name in ("tracks.parquet", "tracks.txt", "tracks_online.parquet", "hypotheses.parquet", "occupancy.npz",
                 "summary.json", "config.json", "animation.gif"):
        assert (out / name).exists(), name
    assert not list(out.glob(".*tmp*"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scans"] == 25 and summary["tracks_from"] == "fg_offline"
    assert {"perception", "smoother"} <= set(summary["time_ms_per_scan"])
    with np.load(out / "occupancy.npz") as z:
        assert z["q"].shape[0] == summary["imputed_scans"] == len(z["scan_index"])
        assert np.all((z["q"] >= 0) & (z["q"] <= 1))
    tab = _tracks(out)
    assert set(np.unique(tab["state"])) <= {"seen", "bridged", "coasting"}
    hyp = pq.read_table(out / "hypotheses.parquet").to_pydict()
    assert set(hyp) >= {"scan_index", "t", "rank", "x", "y", "cov_xx"}


def test_robot_side_ignores_the_ground_truth_in_scans(setting):
    """Scrambling what must not matter: the ground-truth ray labels a simulated scan carries
    (``hit_agent``) change nothing the robot side returns."""
    from socialfg.pipeline.recording import run_recording
    from socialfg.sensing import scan_frames
    from socialfg.types import Scan

    cfg, scene, model, robot = setting
    scans = [sf.scan for sf in scan_frames(scene.trajectories, scene.obstacles, robot, cfg=cfg.sensing,
                                           rng=np.random.default_rng(3))][:30]
    rng = np.random.default_rng(9)
    scrambled = [Scan(s.t, s.pose, s.angles, s.ranges, rng.integers(-1, 500, len(s.angles))) for s in scans]
    assert any(np.any(s.hit_agent >= 0) for s in scans)
    a = run_recording(scans, model, cfg=cfg, rng=np.random.default_rng(1))
    b = run_recording(scrambled, model, cfg=cfg, rng=np.random.default_rng(1))
    for name in ("vanilla", "fg", "fg_offline"):
        for ta, tb in zip(a.tracks[name], b.tracks[name]):
            np.testing.assert_array_equal(ta.track_id, tb.track_id)
            np.testing.assert_array_equal(ta.pos, tb.pos)
    for ha, hb in zip(a.hypotheses, b.hypotheses):
        assert [h.pos.tolist() for h in ha] == [h.pos.tolist() for h in hb]


def test_motion_confirmation_reaches_every_tracker_only_with_the_background_map():
    import dataclasses

    from socialfg.config import Config
    from socialfg.pipeline.recording import motion_confirmed

    cfg = Config()
    assert motion_confirmed(cfg) is cfg  # the map off (simulated robots): nothing changes
    on = dataclasses.replace(cfg, background=dataclasses.replace(cfg.background, enabled=True, confirm_motion_m=0.4))
    got = motion_confirmed(on)
    assert got.tracking.confirm_motion_m == 0.4 and got.offline.min_travel_m == 0.4
    assert got.background == on.background and got.graph == on.graph
    off = dataclasses.replace(on, background=dataclasses.replace(on.background, confirm_motion_m=0.0))
    assert motion_confirmed(off) is off


def test_a_recorded_bag_feeds_the_smoother_no_weak_detections_unless_asked():
    import dataclasses

    from socialfg.config import Config
    from socialfg.pipeline.robot import background_rules

    cfg = dataclasses.replace(Config(), offline=dataclasses.replace(Config().offline, weak_score=0.1))
    assert background_rules(cfg) is cfg
    on = dataclasses.replace(cfg, background=dataclasses.replace(cfg.background, enabled=True))
    got = background_rules(on)
    assert got.offline.weak_score >= got.detection.score_threshold  # the weak band is empty
    assert got.offline.min_travel_m == on.background.confirm_motion_m  # motion confirmation as before
    asked = dataclasses.replace(on, background=dataclasses.replace(on.background, weak_detections=True))
    assert background_rules(asked).offline.weak_score == cfg.offline.weak_score
