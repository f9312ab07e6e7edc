"""Fixtures for the bag tests: a known robot run, and hand-made ROS1 bags for the bad cases."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from socialfg.io.bags import ScanGeometry
from socialfg.types import Scan

N_RAYS = 1081  # 270 deg in 0.25 deg steps, both ends included
LASER_OFFSET = np.array([0.2, 0.05, 0.3])  # 0.2 m ahead of base_link, yawed by 0.3 rad


def _f32(x: float) -> float:
    """LaserScan angles and ranges are float32 on the wire: use values that survive it exactly."""
    return float(np.float32(x))


@dataclass(frozen=True)
class Run:
    """A known robot run: scans, base poses (T, 3) in odom, laser offset (3,), geometry."""

    scans: list[Scan]
    base_poses: np.ndarray
    laser_offset: np.ndarray
    geometry: ScanGeometry


@pytest.fixture
def geometry() -> ScanGeometry:
    a0, inc = _f32(-0.75 * np.pi), _f32(np.radians(0.25))
    return ScanGeometry(a0, _f32(a0 + (N_RAYS - 1) * inc), inc, _f32(0.05), 25.0, N_RAYS, "laser")


@pytest.fixture
def run(geometry: ScanGeometry) -> Run:
    """12 scans at 10 Hz along an arc whose heading crosses +-pi; ~20 % of rays without return."""
    rng = np.random.default_rng(7)
    t = 1000.0 + 0.1 * np.arange(12)
    s = t - t[0]
    heading = 2.9 + 0.6 * s  # 2.9 -> 3.56 rad: wraps through pi
    base = np.column_stack([3.0 + 2.0 * np.sin(s), -1.0 + 2.0 * (1 - np.cos(s)), np.angle(np.exp(1j * heading))])
    scans = []
    for k in range(len(t)):
        r = rng.uniform(0.1, 24.0, N_RAYS).astype(np.float32).astype(np.float64)
        r[rng.random(N_RAYS) < 0.2] = np.inf
        scans.append(Scan(float(t[k]), np.zeros(3), geometry.angles(), r, np.full(N_RAYS, -1)))
    return Run(scans, base, LASER_OFFSET.copy(), geometry)


class RawBag:
    """Hand-made ROS1 messages (Noetic store plus tf2_msgs/TFMessage), for bags write_bag won't make."""

    def __init__(self) -> None:
        self.store = get_typestore(Stores.ROS1_NOETIC)
        self.store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                               "tf2_msgs/msg/TFMessage"))
        self.t = self.store.types

    def header(self, t: float, frame: str):
        ns = round(t * 1e9)
        stamp = self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return self.t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)

    def quat(self, yaw: float):
        return self.t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2))

    def scan(self, t: float, ranges, *, angle_min=-1.0, angle_increment=0.5, n_angles=None,
             range_min=0.1, range_max=10.0, frame="laser"):
        """A LaserScan; ``angle_max`` spans ``n_angles`` rays (default ``len(ranges)``)."""
        n = len(ranges) if n_angles is None else n_angles
        return ("/scan", "sensor_msgs/msg/LaserScan", t, self.t["sensor_msgs/msg/LaserScan"](
            header=self.header(t, frame), angle_min=angle_min, angle_max=angle_min + (n - 1) * angle_increment,
            angle_increment=angle_increment, time_increment=0.0, scan_time=0.1, range_min=range_min,
            range_max=range_max, ranges=np.asarray(ranges, np.float32), intensities=np.zeros(0, np.float32)))

    def odom(self, t: float, x: float, y: float, yaw: float, *, topic="/odom", child="base_link"):
        g = self.t
        pose = g["geometry_msgs/msg/PoseWithCovariance"](pose=g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=self.quat(yaw)),
            covariance=np.zeros(36))
        zero = g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = g["geometry_msgs/msg/TwistWithCovariance"](
            twist=g["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36))
        return (topic, "nav_msgs/msg/Odometry", t, g["nav_msgs/msg/Odometry"](
            header=self.header(t, "odom"), child_frame_id=child, pose=pose, twist=twist))

    def tf(self, t: float, parent: str, child: str, x: float, y: float, yaw: float, *, static=False):
        g = self.t
        tr = g["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child,
            transform=g["geometry_msgs/msg/Transform"](
                translation=g["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=self.quat(yaw)))
        topic = "/tf_static" if static else "/tf"
        return (topic, "tf2_msgs/msg/TFMessage", t, g["tf2_msgs/msg/TFMessage"](transforms=[tr]))

    def write(self, path: Path, messages, *, empty_topics=()) -> Path:
        """Write ``(topic, msgtype, t, msg)`` tuples (bag time = t) plus message-less topics."""
        with Writer(path) as w:
            conns = {}
            for topic, msgtype in [(m[0], m[1]) for m in messages] + list(empty_topics):
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=self.store)
            for topic, msgtype, t, msg in sorted(messages, key=lambda m: m[2]):
                w.write(conns[topic], round(t * 1e9), self.store.serialize_ros1(msg, msgtype))
        return path


@pytest.fixture
def raw_bag() -> RawBag:
    return RawBag()


@pytest.fixture
def real_bag(repo_root: Path) -> Path:
    """The leg_tracker recording (see data/real-scans/leg_tracker/SOURCES.md)."""
    return repo_root / "data" / "real-scans" / "leg_tracker" / "positive_3_extracted.bag"
