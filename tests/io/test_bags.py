"""ROS bags in and out (socialfg.io.bags): round trips with known answers, the real leg_tracker
bag, and every bad-input case raising a one-line InputError naming the file."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from socialfg.errors import DataFormatError, InputError
from socialfg.io.bag_read import interpolate_poses, se2_compose, se2_inverse
from socialfg.io.bags import ScanGeometry, list_topics, read_bag, write_bag

FORMATS = ["ros1", "ros2", "ros2-db3"]


def _bag_path(tmp_path: Path, fmt: str, stem: str = "run") -> Path:
    return tmp_path / (f"{stem}.bag" if fmt == "ros1" else stem)


def _write(tmp_path: Path, run, fmt: str, *, stem: str = "run", **kw) -> Path:
    return write_bag(_bag_path(tmp_path, fmt, stem), scans=run.scans, base_poses=run.base_poses,
                     laser_offset=run.laser_offset, geometry=run.geometry, fmt=fmt, **kw)


def _pose_err(a: np.ndarray, b: np.ndarray) -> float:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[..., 2] = np.angle(np.exp(1j * d[..., 2]))
    return float(np.max(np.abs(d)))


def _assert_one_line(exc: pytest.ExceptionInfo, path) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg, msg
    return msg


# --- SE(2) helpers and interpolation -------------------------------------------------------------

def test_se2_compose_and_inverse_known_answer():
    a = np.array([1.0, 2.0, np.pi / 2])
    assert _pose_err(se2_compose(a, [1.0, 0.0, np.pi / 2]), [1.0, 3.0, np.pi]) < 1e-12
    assert _pose_err(se2_compose(a, se2_inverse(a)), np.zeros(3)) < 1e-12


def test_interpolate_poses_shortest_arc_and_clamp():
    ns = np.array([0, 1_000_000_000], dtype=np.int64)
    poses = np.array([[0.0, 0.0, 3.0], [1.0, 2.0, -3.0]])  # 3.0 -> -3.0 the short way goes through pi
    q = np.array([-5, 250_000_000, 500_000_000, 2_000_000_000], dtype=np.int64)
    out, outside = interpolate_poses(ns, poses, q)
    assert outside == 2
    assert _pose_err(out[1], [0.25, 0.5, 3.0 + 0.25 * (2 * np.pi - 6.0)]) < 1e-12
    assert _pose_err(out[2], [0.5, 1.0, np.pi]) < 1e-12
    assert _pose_err(out[0], poses[0]) == 0 and _pose_err(out[3], poses[1]) == 0


# --- round trips --------------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", FORMATS, ids=FORMATS)
@pytest.mark.parametrize("mode", ["odom", "tf"], ids=["odom", "tf"])
def test_round_trip(tmp_path, run, fmt, mode):
    path = _write(tmp_path, run, fmt, no_return="nan")
    kw = {"odom_topic": "/odom"} if mode == "odom" else {"use_tf": True}
    rec = read_bag(path, scan_topic="/scan", **kw)
    assert rec.pose_source == mode and rec.scan_topic == "/scan" and len(rec.scans) == len(run.scans)
    assert rec.geometry == run.geometry
    expected = se2_compose(run.base_poses, run.laser_offset)
    for got, want, pose in zip(rec.scans, run.scans, expected):
        np.testing.assert_array_equal(got.ranges, want.ranges)  # inf where no return, NaN in the bag
        np.testing.assert_array_equal(got.angles, run.geometry.angles())
        assert abs(got.t - want.t) < 1e-9
        assert _pose_err(got.pose, pose) < 1e-9
        assert np.all(got.hit_agent == -1)
    assert _pose_err(rec.base_poses, run.base_poses) < 1e-9
    assert _pose_err(rec.laser_offset, run.laser_offset) < 1e-9
    np.testing.assert_allclose(rec.scans[0].angles[[0, -1]], [-0.75 * np.pi, 0.75 * np.pi], atol=1e-6)


@pytest.mark.parametrize("no_return", ["inf", "nan", "max"])
def test_no_return_conventions_read_back_as_inf(tmp_path, run, no_return):
    path = _write(tmp_path, run, "ros1", no_return=no_return)
    rec = read_bag(path, scan_topic="scan", max_scans=2)  # a missing leading slash is forgiven
    assert len(rec.scans) == 2 and rec.pose_source == "none"
    for got, want in zip(rec.scans, run.scans):
        np.testing.assert_array_equal(got.ranges, want.ranges)


def test_without_pose_source_the_pose_is_the_laser_mount(tmp_path, run):
    rec = read_bag(_write(tmp_path, run, "ros2"), scan_topic="/scan")
    assert rec.pose_source == "none" and np.all(rec.base_poses == 0)
    for s in rec.scans:
        assert _pose_err(s.pose, run.laser_offset) < 1e-12


def test_ros2_bag_opens_by_folder_metadata_or_storage_file(tmp_path, run):
    folder = _write(tmp_path, run, "ros2")
    assert sorted(p.name for p in folder.iterdir()) == ["metadata.yaml", "run.mcap"]
    want = read_bag(folder, scan_topic="/scan", odom_topic="/odom")
    for path in (folder / "metadata.yaml", folder / "run.mcap"):
        got = read_bag(path, scan_topic="/scan", odom_topic="/odom")
        assert [s.t for s in got.scans] == [s.t for s in want.scans]
        assert _pose_err(got.base_poses, want.base_poses) == 0


def test_list_topics(tmp_path, run):
    assert list_topics(_write(tmp_path, run, "ros2-db3")) == {
        "/odom": "nav_msgs/msg/Odometry", "/scan": "sensor_msgs/msg/LaserScan",
        "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"}


def test_odometry_is_interpolated_at_scan_stamps_and_clamped(tmp_path, raw_bag):
    msgs = [raw_bag.scan(t, [1.0, 2.0, 3.0]) for t in (0.5, 1.5, 2.5)]
    msgs += [raw_bag.odom(1.0, 0.0, 0.0, 3.0), raw_bag.odom(2.0, 1.0, 2.0, -3.0)]
    msgs += [raw_bag.tf(0.0, "base_link", "laser", 0.2, 0.0, 0.0, static=True)]
    rec = read_bag(raw_bag.write(tmp_path / "b.bag", msgs), scan_topic="/scan", odom_topic="/odom")
    assert _pose_err(rec.base_poses, [[0, 0, 3.0], [0.5, 1.0, np.pi], [1.0, 2.0, -3.0]]) < 1e-7
    assert _pose_err(rec.scans[1].pose, [0.5 - 0.2, 1.0, np.pi]) < 1e-7  # laser 0.2 m ahead, facing -x


def test_zero_header_stamp_falls_back_to_bag_time(tmp_path, raw_bag):
    topic, msgtype, _, msg = raw_bag.scan(0.0, [1.0, 2.0])
    rec = read_bag(raw_bag.write(tmp_path / "b.bag", [(topic, msgtype, 1.5, msg)]), scan_topic="/scan")
    assert rec.scans[0].t == pytest.approx(1.5, abs=1e-9)


def test_tf_chain_of_several_transforms_and_ros1_slashes(tmp_path, raw_bag):
    msgs = [raw_bag.scan(t, [1.0, 2.0, 3.0], frame="laser") for t in (1.0, 2.0)]
    msgs += [raw_bag.tf(t, "/odom", "/base_footprint", t, 0.0, np.pi / 2) for t in (1.0, 2.0)]
    msgs += [raw_bag.tf(0.0, "base_footprint", "base_link", 0.0, 0.0, 0.0, static=True),
             raw_bag.tf(0.0, "base_link", "mount", 0.5, 0.0, np.pi / 2, static=True),
             raw_bag.tf(0.0, "mount", "laser", 0.1, 0.0, 0.0, static=True)]
    path = raw_bag.write(tmp_path / "b.bag", msgs)
    rec = read_bag(path, scan_topic="/scan", use_tf=True, base_frame="base_footprint")
    # laser in base_footprint: (0.5, 0.1, pi/2); base at (t, 0) facing +y
    assert _pose_err(rec.laser_offset, [0.5, 0.1, np.pi / 2]) < 1e-7
    assert _pose_err(rec.scans[1].pose, [2.0 - 0.1, 0.5, np.pi]) < 1e-7
    # the mount is honoured without a pose source too
    assert _pose_err(read_bag(path, scan_topic="/scan").scans[0].pose, [0.5, 0.1, np.pi / 2]) < 1e-7


def test_ray_count_tolerance_is_one(tmp_path, raw_bag):
    """len(ranges) within +-1 of the angles' count is accepted; its angles follow angle_min."""
    msgs = [raw_bag.scan(1.0, [1.0] * 5, n_angles=4), raw_bag.scan(2.0, [1.0] * 5, n_angles=6)]
    rec = read_bag(raw_bag.write(tmp_path / "b.bag", msgs), scan_topic="/scan")
    assert [s.angles.size for s in rec.scans] == [5, 5]
    np.testing.assert_allclose(rec.scans[0].angles, -1.0 + 0.5 * np.arange(5), atol=1e-7)
    bad = raw_bag.write(tmp_path / "c.bag", msgs + [raw_bag.scan(3.0, [1.0] * 5, n_angles=7)])
    with pytest.raises(InputError, match="scan 2 .*5 ranges.*7 rays") as e:
        read_bag(bad, scan_topic="/scan")
    _assert_one_line(e, bad)


def test_invalid_readings_become_inf(tmp_path, raw_bag):
    r = [np.nan, np.inf, -np.inf, 0.0, 0.05, 0.1, 5.0, 10.0, 10.5]
    rec = read_bag(raw_bag.write(tmp_path / "b.bag", [raw_bag.scan(1.0, r)]), scan_topic="/scan")
    want = [np.inf] * 5 + [np.float32(0.1), 5.0, 10.0, np.inf]  # [range_min, range_max] = [0.1, 10]
    np.testing.assert_array_equal(rec.scans[0].ranges, np.asarray(want, dtype=np.float64))


# --- the real recording ---------------------------------------------------------------------------

@pytest.mark.slow
def test_real_leg_tracker_bag(real_bag):
    rec = read_bag(real_bag, scan_topic="/training_scan")
    g = rec.geometry
    assert len(rec.scans) == 175 and g.n_rays == 768 and g.range_max == 11.0
    assert g.frame_id == "right_laser" and rec.pose_source == "none"
    assert np.isclose(g.angle_min, -0.75 * np.pi) and np.isclose(g.angle_increment, 0.0061359, atol=1e-7)
    assert all(s.ranges.size == 768 and s.angles.size == 768 for s in rec.scans)
    assert all(np.all(s.pose == 0) for s in rec.scans)
    finite = np.concatenate([s.ranges[np.isfinite(s.ranges)] for s in rec.scans])
    assert finite.min() >= g.range_min and finite.max() <= 11.0
    n_inf = [int(np.isinf(s.ranges).sum()) for s in rec.scans]
    assert min(n_inf) > 0  # the zeros of the bag (no return) became inf
    t = np.array([s.t for s in rec.scans])
    assert 1.39e9 < t[0] < 1.40e9 and np.all(np.diff(t) > 0)  # header stamps, not bag time (2015)


# --- bad input --------------------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", FORMATS, ids=FORMATS)
def test_truncated_bag(tmp_path, run, fmt):
    path = _write(tmp_path, run, fmt)
    storage = path if fmt == "ros1" else next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFormatError) as e:
        read_bag(path, scan_topic="/scan")
    _assert_one_line(e, path)


@pytest.mark.parametrize("name", ["junk.bag", "junk.mcap", "junk.db3"])
def test_random_bytes(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(np.random.default_rng(3).bytes(20_000))
    with pytest.raises(DataFormatError) as e:
        read_bag(path, scan_topic="/scan")
    _assert_one_line(e, path)


def test_missing_path_and_unknown_suffix(tmp_path):
    with pytest.raises(InputError, match="no such file") as e:
        read_bag(tmp_path / "nope.bag", scan_topic="/scan")
    _assert_one_line(e, tmp_path / "nope.bag")
    (tmp_path / "scan.csv").write_text("1,2\n")
    with pytest.raises(DataFormatError, match="not a bag") as e:
        list_topics(tmp_path / "scan.csv")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataFormatError, match="no metadata.yaml"):
        read_bag(tmp_path / "empty", scan_topic="/scan")


def test_missing_scan_topic_lists_the_laser_scan_topics(real_bag):
    with pytest.raises(InputError, match="/training_scan") as e:
        read_bag(real_bag, scan_topic="/scan")
    assert "/leg_cluster_positions" not in _assert_one_line(e, real_bag)


def test_wrong_topic_types(tmp_path, run):
    path = _write(tmp_path, run, "ros1")
    with pytest.raises(InputError, match="'/odom' has type nav_msgs/msg/Odometry") as e:
        read_bag(path, scan_topic="/odom")
    _assert_one_line(e, path)
    with pytest.raises(InputError, match="'/tf' has type tf2_msgs/msg/TFMessage") as e:
        read_bag(path, scan_topic="/scan", odom_topic="/tf")
    with pytest.raises(InputError, match="no odometry topic '/wheel_odom'.* /odom") as e:
        read_bag(path, scan_topic="/scan", odom_topic="/wheel_odom")
    _assert_one_line(e, path)


def test_topic_without_messages(tmp_path, raw_bag):
    path = raw_bag.write(tmp_path / "b.bag", [raw_bag.scan(1.0, [1.0, 2.0])],
                         empty_topics=[("/front_scan", "sensor_msgs/msg/LaserScan"),
                                       ("/odom", "nav_msgs/msg/Odometry")])
    with pytest.raises(InputError, match="'/front_scan' has no messages") as e:
        read_bag(path, scan_topic="/front_scan")
    _assert_one_line(e, path)
    with pytest.raises(InputError, match="odometry topic '/odom' has no messages"):
        read_bag(path, scan_topic="/scan", odom_topic="/odom")


def test_all_readings_invalid(tmp_path, raw_bag):
    msgs = [raw_bag.scan(1.0, [np.nan, 0.0, 11.0]), raw_bag.scan(2.0, [np.inf, 0.01, 0.0])]
    path = raw_bag.write(tmp_path / "b.bag", msgs)
    with pytest.raises(InputError, match="no valid reading in any of the 2 scans") as e:
        read_bag(path, scan_topic="/scan")
    _assert_one_line(e, path)


@pytest.mark.parametrize("inc", [0.0, -0.5])
def test_non_positive_angle_increment(tmp_path, raw_bag, inc):
    path = raw_bag.write(tmp_path / "b.bag", [raw_bag.scan(1.0, [1.0, 2.0], angle_increment=inc, n_angles=1)])
    with pytest.raises(InputError, match="scan 0 .*angle_increment must be > 0") as e:
        read_bag(path, scan_topic="/scan")
    _assert_one_line(e, path)


def test_use_tf_without_a_chain_lists_the_frames(tmp_path, run, real_bag):
    path = _write(tmp_path, run, "ros1")
    with pytest.raises(InputError, match="from 'odom' to 'base_footprint'.*base_link, laser, odom") as e:
        read_bag(path, scan_topic="/scan", use_tf=True, base_frame="base_footprint")
    _assert_one_line(e, path)
    with pytest.raises(InputError, match="frames in the bag: none"):
        read_bag(real_bag, scan_topic="/training_scan", use_tf=True)
    with pytest.raises(InputError, match="not both"):
        read_bag(path, scan_topic="/scan", use_tf=True, odom_topic="/odom")


# --- write_bag ------------------------------------------------------------------------------------

def test_write_is_atomic_and_refuses_to_overwrite(tmp_path, run):
    path = _write(tmp_path, run, "ros1")
    assert sorted(os.listdir(tmp_path)) == ["run.bag"]  # no temporary left beside it
    with pytest.raises(InputError, match="exists already") as e:
        _write(tmp_path, run, "ros1")
    _assert_one_line(e, path)
    folder = _write(tmp_path, run, "ros2")
    shorter = type(run)(run.scans[:3], run.base_poses[:3], run.laser_offset, run.geometry)
    _write(tmp_path, shorter, "ros2", overwrite=True)
    assert len(read_bag(folder, scan_topic="/scan").scans) == 3
    assert sorted(os.listdir(tmp_path)) == ["run", "run.bag"]


def test_write_failure_leaves_nothing(tmp_path, run):
    with pytest.raises(InputError, match="base_poses"):
        write_bag(tmp_path / "x.bag", scans=run.scans, base_poses=run.base_poses[:-1],
                  laser_offset=run.laser_offset, geometry=run.geometry, fmt="ros1")
    assert os.listdir(tmp_path) == []


def test_failing_writer_leaves_no_half_written_bag(tmp_path, run, monkeypatch):
    from rosbags.rosbag1 import Writer

    calls = []

    def write_then_fail(self, connection, timestamp, data):
        calls.append(timestamp)
        if len(calls) > 5:
            raise OSError("No space left on device")

    monkeypatch.setattr(Writer, "write", write_then_fail)
    with pytest.raises(InputError, match="cannot write bag: OSError: No space left") as e:
        _write(tmp_path, run, "ros1")
    _assert_one_line(e, tmp_path / "run.bag")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("change, match", [
    ({"fmt": "ros3"}, "fmt must be one of"),
    ({"no_return": "zero"}, "no_return must be one of"),
    ({"path": "x.mcap"}, "must end in .bag"),
    ({"path": "missing/x.bag"}, "does not exist"),
    ({"odom_topic": "/scan"}, "must differ"),
], ids=["fmt", "no_return", "suffix", "parent", "topics"])
def test_write_bad_arguments(tmp_path, run, change, match):
    kw = {"path": "x.bag", "fmt": "ros1"} | change
    path = tmp_path / kw.pop("path")
    with pytest.raises(InputError, match=match) as e:
        write_bag(path, scans=run.scans, base_poses=run.base_poses, laser_offset=run.laser_offset,
                  geometry=run.geometry, **kw)
    _assert_one_line(e, path)


def test_write_rejects_scans_that_disagree_with_the_geometry(tmp_path, run):
    g = run.geometry
    coarse = ScanGeometry(g.angle_min, g.angle_max, 2 * g.angle_increment, g.range_min, g.range_max,
                          (g.n_rays + 1) // 2, g.frame_id)
    with pytest.raises(InputError, match="scan 0"):
        write_bag(tmp_path / "x.bag", scans=run.scans, base_poses=run.base_poses,
                  laser_offset=run.laser_offset, geometry=coarse, fmt="ros1")
    with pytest.raises(InputError, match="angle_increment"):
        ScanGeometry(0.0, 1.0, 0.0, 0.1, 10.0, 1, "laser")
