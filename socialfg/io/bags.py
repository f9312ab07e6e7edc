"""ROS bags in and out (ROS1 ``.bag``, ROS2 ``.mcap`` / ``.db3``) with ``rosbags``, no ROS install.

A bag is a source of the robot pipeline: :func:`read_bag` turns a LaserScan topic plus odometry or
tf into a :class:`Recording` of :class:`~socialfg.types.Scan` (laser pose in the world = odom
frame). :func:`write_bag` goes the other way (LaserScan, Odometry, ``/tf``, ``/tf_static``), e.g. to
replay a simulated dataset robot in ROS tools. :func:`list_topics` says what a bag holds. Every
user mistake raises :class:`~socialfg.errors.InputError` (or its child ``DataFormatError``) with a
one-line message naming the file.
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import InputError, ShapeError
from socialfg.io.bag_read import (
    TfTree,
    find_topic,
    frame_name,
    interpolate_poses,
    iter_messages,
    open_bag,
    pose_from_ros,
    read_tf,
    se2_compose,
    stamp_ns,
    topic_types,
)
from socialfg.io.bag_write import write_bag
from socialfg.types import Scan

__all__ = ["Recording", "ScanGeometry", "list_topics", "read_bag", "write_bag"]

log = logging.getLogger(__name__)

LASER_SCAN: Final = "sensor_msgs/msg/LaserScan"
ODOMETRY: Final = "nav_msgs/msg/Odometry"
POSE_SOURCES: Final = ("odom", "tf", "none")
# Drivers disagree on whether angle_max is the last ray or one past it (see _decode_scan).
RAY_COUNT_TOLERANCE: Final = 1


@dataclass(frozen=True, slots=True)
class ScanGeometry:
    """The LaserScan geometry as the message says it.

    Attributes:
        angle_min, angle_max: radians, laser frame, first and last ray as the message states.
        angle_increment: radians between rays, > 0.
        range_min, range_max: metres; readings outside this interval are no returns.
        n_rays: rays per scan (the length of ``ranges``).
        frame_id: the laser frame, as in the message header.
    """

    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    n_rays: int
    frame_id: str

    def __post_init__(self) -> None:
        if not (np.isfinite(self.angle_increment) and self.angle_increment > 0):
            raise ShapeError(f"ScanGeometry.angle_increment: expected > 0, found {self.angle_increment}")
        if not (0 <= self.range_min < self.range_max < np.inf):
            raise ShapeError(f"ScanGeometry: expected 0 <= range_min < range_max < inf, found "
                             f"{self.range_min}, {self.range_max}")
        if self.n_rays < 1:
            raise ShapeError(f"ScanGeometry.n_rays: expected >= 1, found {self.n_rays}")

    def angles(self) -> NDArray:
        """(n_rays,) float64 ray angles, radians, laser frame: ``angle_min + i * angle_increment``."""
        return self.angle_min + np.arange(self.n_rays) * self.angle_increment


@dataclass(frozen=True, slots=True)
class Recording:
    """A recorded robot run read from a bag.

    Attributes:
        source: the bag path as given.
        scan_topic: the LaserScan topic as spelled in the bag.
        geometry: the first scan's geometry (each Scan carries its own ``angles``).
        scans: one Scan per message: ``t`` header stamp, s (bag time when the stamp is 0);
            ``pose`` (3,) laser pose in the world (odom) frame; ``angles`` (R,) rad, laser frame;
            ``ranges`` (R,) m, ``inf`` = no return; ``hit_agent`` -1 everywhere.
        pose_source: ``"odom"``, ``"tf"`` or ``"none"`` (world = robot frame: each pose is the
            laser offset).
        base_poses: (T, 3) float64 base frame pose in the world at each scan (x, y m; theta rad);
            zeros when ``pose_source == "none"``.
        laser_offset: (3,) float64 laser pose in the base frame (x, y m; yaw rad) at the first
            scan; zeros if unknown.
    """

    source: str
    scan_topic: str
    geometry: ScanGeometry
    scans: list[Scan]
    pose_source: str
    base_poses: NDArray
    laser_offset: NDArray

    def __post_init__(self) -> None:
        if self.pose_source not in POSE_SOURCES:
            raise ShapeError(f"Recording.pose_source: expected one of {POSE_SOURCES}, found {self.pose_source!r}")
        for attr, shape in (("base_poses", (len(self.scans), 3)), ("laser_offset", (3,))):
            a = np.array(getattr(self, attr), dtype=np.float64)
            if a.shape != shape:
                raise ShapeError(f"Recording.{attr}: expected shape {shape}, found {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, attr, a)

    def __len__(self) -> int:
        return len(self.scans)


def list_topics(path: str | os.PathLike) -> dict[str, str]:
    """Topics of a bag and their message types, e.g. ``{"/scan": "sensor_msgs/msg/LaserScan"}``.

    Raises:
        InputError: the path does not exist. DataFormatError: not a readable bag.
    """
    with open_bag(path) as reader:
        return topic_types(reader, str(path))


def read_bag(path: str | os.PathLike, *, scan_topic: str, odom_topic: str | None = None,
             use_tf: bool = False, base_frame: str = "base_link", odom_frame: str = "odom",
             max_scans: int | None = None) -> Recording:
    """Read LaserScans and robot poses from a ROS1 or ROS2 bag.

    Pose of each scan, in the order tried: ``nav_msgs/Odometry`` on ``odom_topic``; the tf chain
    ``odom_frame -> base_frame -> scan frame`` from ``/tf`` and ``/tf_static`` when ``use_tf``
    (chains of any length compose); else none (world = robot frame). Poses are interpolated at
    each scan stamp (linear in x, y; shortest arc in yaw). Scans outside the pose stamps' time
    range get the nearest pose (clamped, logged as a warning), never an extrapolation. The
    laser's mount (base frame -> scan frame) comes from ``/tf_static`` (from ``/tf`` when the
    static tree lacks it, as ROS1 ``static_transform_publisher`` publishes there) in every mode,
    so ``Scan.pose`` is the laser's pose; with odometry the base frame is the odometry's
    ``child_frame_id`` when set. Without a mount transform the laser sits at the base origin.

    Args:
        path: a ``.bag`` file, a ROS2 bag folder, or its ``metadata.yaml``, ``.mcap`` or ``.db3``.
        scan_topic: the LaserScan topic (a missing leading slash is forgiven either way).
        odom_topic: a ``nav_msgs/Odometry`` topic of the base frame in the odom frame.
        use_tf: take poses from the tf tree instead (not together with ``odom_topic``).
        base_frame, odom_frame: tf frame ids (a ROS1 leading slash is ignored).
        max_scans: read only the first this many scans.
    Returns:
        The Recording; ranges are ``inf`` wherever the reading is NaN, ±inf, <= 0 or outside
        ``[range_min, range_max]`` (REP 117: both ends valid).
    Raises:
        InputError: a missing path, topic or transform chain; a topic of the wrong type; no scans;
            a ray count that disagrees with the angles; no valid reading in any scan; a
            non-positive angle increment. DataFormatError: an unreadable, truncated or
            corrupted bag.
    """
    name = str(path)
    if use_tf and odom_topic:
        raise InputError(f"{name}: give odom_topic or use_tf, not both")
    if max_scans is not None and max_scans < 1:
        raise InputError(f"{name}: max_scans must be >= 1, found {max_scans}")
    base_frame, odom_frame = frame_name(base_frame), frame_name(odom_frame)
    with open_bag(path) as reader:
        topics = topic_types(reader, name)
        topic = find_topic(topics, scan_topic, (LASER_SCAN,), name=name, role="scan")
        ns, angles, ranges, geometry = _read_scans(reader, topic, name=name, max_scans=max_scans)
        odom = None
        if odom_topic:
            odom_found = find_topic(topics, odom_topic, (ODOMETRY,), name=name, role="odometry")
            odom = _read_odom(reader, odom_found, name=name)
            base_frame = odom[2] or base_frame
        tree = read_tf(reader, topics, name=name, dynamic=use_tf)
        laser = frame_name(geometry.frame_id)
        if not use_tf and laser and tree.lookup(base_frame, laser, ns[:1]) is None:
            tree = read_tf(reader, topics, name=name, dynamic=True)
    if use_tf:
        base = _chain(tree, odom_frame, base_frame, ns, name=name)
        offset = _chain(tree, base_frame, laser, ns, name=name)
        source = "tf"
    else:
        found = tree.lookup(base_frame, laser, ns) if laser else None
        if found is None:
            log.info("%s: no transform %s -> %r; the laser sits at the base origin", name, base_frame, laser)
        offset = found[0] if found is not None else np.zeros((len(ns), 3))
        if odom is not None:
            base, outside = interpolate_poses(odom[0], odom[1], ns)
            _warn_clamped(name, outside, len(ns), odom_topic)
            source = "odom"
        else:
            base, source = np.zeros((len(ns), 3)), "none"
    poses = se2_compose(base, offset)
    scans = [Scan(float(k) * 1e-9, p, a, r, np.full(len(r), -1, np.int64))
             for k, p, a, r in zip(ns.tolist(), poses, angles, ranges)]
    return Recording(name, topic, geometry, scans, source, base, offset[0])


def _warn_clamped(name: str, outside: int, total: int, what: str | None) -> None:
    if outside:
        log.warning("%s: %d of %d scans lie outside the time range of %s; they take its nearest pose",
                    name, outside, total, what)


def _chain(tree: TfTree, target: str, source: str, ns: NDArray, *, name: str) -> NDArray:
    """(T, 3) pose of ``source`` in ``target`` from the tf tree; InputError listing frames if none."""
    if not source:
        raise InputError(f"{name}: the scans have an empty header.frame_id; cannot look up tf")
    found = tree.lookup(target, source, ns)
    if found is None:
        frames = ", ".join(tree.frames()) or "none"
        raise InputError(f"{name}: no transform chain from {target!r} to {source!r} in /tf and "
                         f"/tf_static; frames in the bag: {frames}")
    _warn_clamped(name, found[1], len(ns), f"tf {target} -> {source}")
    return found[0]


def _read_odom(reader, topic: str, *, name: str) -> tuple[NDArray, NDArray, str]:
    """Odometry stamps (M,) int64 ns, base poses (M, 3) in the odom frame, and the child frame."""
    ns, poses, child = [], [], ""
    for bag_ns, msg in iter_messages(reader, topic, name=name):
        ns.append(stamp_ns(msg.header, bag_ns))
        poses.append(pose_from_ros(msg.pose.pose.position, msg.pose.pose.orientation))
        child = child or frame_name(msg.child_frame_id)
    if not ns:
        raise InputError(f"{name}: odometry topic {topic!r} has no messages")
    order = np.argsort(np.asarray(ns, dtype=np.int64), kind="stable")
    return np.asarray(ns, dtype=np.int64)[order], np.asarray(poses)[order], child


def _read_scans(reader, topic: str, *, name: str, max_scans: int | None):
    """Stamps (T,) int64 ns, per-scan angles and ranges (R,), and the first scan's geometry."""
    ns, angles, ranges, geometry = [], [], [], None
    for k, (bag_ns, msg) in enumerate(iter_messages(reader, topic, name=name)):
        if max_scans is not None and k >= max_scans:
            break
        geom, r = _decode_scan(msg, k, name=name, topic=topic)
        geometry = geometry or geom
        ns.append(stamp_ns(msg.header, bag_ns))
        angles.append(geom.angles())
        ranges.append(r)
    if geometry is None:
        raise InputError(f"{name}: scan topic {topic!r} has no messages")
    if not any(np.isfinite(r).any() for r in ranges):
        raise InputError(f"{name}: no valid reading in any of the {len(ranges)} scans on {topic!r} "
                         f"(all NaN, inf, 0 or outside range_min..range_max)")
    return np.asarray(ns, dtype=np.int64), angles, ranges, geometry


def _decode_scan(msg, k: int, *, name: str, topic: str) -> tuple[ScanGeometry, NDArray]:
    """Geometry and cleaned ranges (R,) m of scan ``k`` (``inf`` = no return).

    Choice: the ray count is ``len(ranges)`` when it is within ±1 of
    ``round((angle_max - angle_min) / angle_increment) + 1``: drivers differ on whether
    ``angle_max`` is the last ray (the real leg_tracker scans: 768 rays, the formula gives 768)
    or one past it, and float32 angles round either way. A larger disagreement means a broken
    message, and guessing which end the rays start from would rotate the scan.
    """
    where = f"{name}: scan {k} on {topic!r}"
    a0, a1, inc = float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment)
    if not (np.isfinite(inc) and inc > 0):
        raise InputError(f"{where}: angle_increment must be > 0, found {inc}")
    if not (np.isfinite(a0) and np.isfinite(a1)):
        raise InputError(f"{where}: angle_min/angle_max must be finite, found {a0}, {a1}")
    rmin, rmax = float(msg.range_min), float(msg.range_max)
    if not (np.isfinite(rmin) and np.isfinite(rmax) and 0 <= rmin < rmax):
        raise InputError(f"{where}: expected 0 <= range_min < range_max < inf, found {rmin}, {rmax}")
    r = np.array(msg.ranges, dtype=np.float64)
    if len(r) == 0:
        raise InputError(f"{where}: the ranges array is empty")
    expected = round((a1 - a0) / inc) + 1
    if abs(len(r) - expected) > RAY_COUNT_TOLERANCE:
        raise InputError(f"{where}: {len(r)} ranges, but angle_min..angle_max in steps of "
                         f"angle_increment gives {expected} rays (tolerance ±{RAY_COUNT_TOLERANCE})")
    with np.errstate(invalid="ignore"):
        r[~np.isfinite(r) | (r <= 0) | (r < rmin) | (r > rmax)] = np.inf
    return ScanGeometry(a0, a1, inc, rmin, rmax, len(r), msg.header.frame_id), r
