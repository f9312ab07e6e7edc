"""Write scans and robot poses as a ROS1 or ROS2 bag (re-exported by :mod:`socialfg.io.bags`)."""
from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from socialfg.errors import InputError
from socialfg.io.bag_read import rosbags_errors
from socialfg.types import Scan

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

    from socialfg.io.bags import ScanGeometry

log = logging.getLogger(__name__)

FORMATS: Final = ("ros1", "ros2", "ros2-db3")
NO_RETURN: Final = ("inf", "nan", "max")
LASER_SCAN: Final = "sensor_msgs/msg/LaserScan"
ODOMETRY: Final = "nav_msgs/msg/Odometry"
TF_MESSAGE: Final = "tf2_msgs/msg/TFMessage"
# rosbags' own ROS1 -> ROS2 latching convention (rosbags.convert.converter.LATCH).
_FOREVER = QosTime(2147483647, 4294967295)
LATCHED_QOS: Final = Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                         _FOREVER, _FOREVER, QosLiveliness.AUTOMATIC, _FOREVER, False)
ROS1_ANGLE_TOL_RAD: Final = 1e-6  # scan.angles vs geometry.angles(): LaserScan angles are float32


def write_bag(path: str | os.PathLike, *, scans: Sequence[Scan], base_poses: NDArray,
              laser_offset: NDArray, geometry: ScanGeometry, fmt: str, scan_topic: str = "/scan",
              odom_topic: str = "/odom", base_frame: str = "base_link", odom_frame: str = "odom",
              laser_frame: str = "laser", no_return: str = "inf", overwrite: bool = False) -> Path:
    """Write LaserScan, Odometry, ``/tf`` and ``/tf_static`` messages as a bag.

    Per scan k, stamped ``scans[k].t`` (header and bag time): ``/tf`` odom -> base, the odometry
    of the base in the odom frame (twist in the base frame from central finite differences,
    zero covariances) and the scan in ``laser_frame``. Once, at the first stamp: ``/tf_static``
    base -> laser from ``laser_offset``, latched (ROS1 ``latching=1``; ROS2 transient-local
    QoS, as rosbags converts latched topics).

    Args:
        path: ``fmt="ros1"``: a ``.bag`` file; ``"ros2"`` / ``"ros2-db3"``: a bag folder, holding
            ``<name>.mcap`` / ``<name>.db3`` and ``metadata.yaml`` (rosbag2 format version 8).
        scans: (T) scans; ``ranges`` (R,) m in the laser frame, ``inf`` = no return; ``angles``
            must equal ``geometry.angles()``; ``pose`` is not written (poses come from below).
        base_poses: (T, 3) float64 base pose in the odom frame at each scan (x, y m; theta rad).
        laser_offset: (3,) float64 laser pose in the base frame (x, y m; yaw rad).
        geometry: the LaserScan geometry (its ``frame_id`` yields to ``laser_frame``).
        fmt: ``"ros1"``, ``"ros2"`` (MCAP storage) or ``"ros2-db3"`` (SQLite storage).
        no_return: how ``inf``/NaN ranges are written: ``"inf"``, ``"nan"`` or ``"max"``
            (``range_max + 1``, out of range), the three conventions drivers use.
        overwrite: replace an existing file or folder at ``path`` (else InputError).
    Returns:
        The path written.
    Raises:
        InputError: bad arguments, inconsistent shapes, a missing parent folder, an existing
            target without ``overwrite``, or rosbags failed to write (e.g. a full disk).

    Choice: atomic. The bag is written inside a temporary sibling folder and renamed into place
    at the end; a failure leaves nothing at ``path``. Overwriting a folder moves the old one
    aside first, so for an instant neither exists (a file is replaced atomically).
    """
    target, name = Path(path), str(path)
    ns, base, offset = _check_args(target, scans, base_poses, laser_offset, geometry, fmt, no_return, overwrite)
    ros1 = fmt == "ros1"
    store = _typestore(ros1)
    if len({scan_topic, odom_topic, "/tf", "/tf_static"}) < 4:
        raise InputError(f"{name}: scan_topic {scan_topic!r} and odom_topic {odom_topic!r} must differ "
                         f"from each other and from /tf, /tf_static")
    names = {"scan": scan_topic, "odom": odom_topic, "base": base_frame, "world": odom_frame, "laser": laser_frame}
    messages = _build_messages(store, ros1, scans, ns, base, offset, geometry, names, no_return)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        inner = tmp / target.name
        with rosbags_errors(name, "cannot write bag", InputError):
            _write(inner, store, ros1, fmt, messages)
        if target.exists() or target.is_symlink():
            os.rename(target, tmp / "replaced")
        os.rename(inner, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("%s: wrote %d scans (%s)", name, len(scans), fmt)
    return target


def _check_args(target: Path, scans, base_poses, laser_offset, geometry, fmt: str, no_return: str,
                overwrite: bool) -> tuple[NDArray, NDArray, NDArray]:
    """Stamps (T,) int64 ns, base poses (T, 3) and laser offset (3,), validated."""
    name = str(target)
    if fmt not in FORMATS:
        raise InputError(f"{name}: fmt must be one of {', '.join(FORMATS)}, found {fmt!r}")
    if no_return not in NO_RETURN:
        raise InputError(f"{name}: no_return must be one of {', '.join(NO_RETURN)}, found {no_return!r}")
    if fmt == "ros1" and target.suffix != ".bag":
        raise InputError(f"{name}: a ROS1 bag must end in .bag")
    if not target.parent.is_dir():
        raise InputError(f"{name}: folder {target.parent} does not exist")
    if (target.exists() or target.is_symlink()) and not overwrite:
        raise InputError(f"{name}: exists already (pass overwrite=True to replace it)")
    if len(scans) == 0:
        raise InputError(f"{name}: no scans to write")
    base = np.asarray(base_poses, dtype=np.float64)
    offset = np.asarray(laser_offset, dtype=np.float64)
    if base.shape != (len(scans), 3) or not np.all(np.isfinite(base)):
        raise InputError(f"{name}: base_poses must be finite of shape ({len(scans)}, 3), found {base.shape}")
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise InputError(f"{name}: laser_offset must be finite of shape (3,), found {offset.shape}")
    angles = geometry.angles()
    for k, s in enumerate(scans):
        if len(s.ranges) != geometry.n_rays or np.max(np.abs(s.angles - angles)) > ROS1_ANGLE_TOL_RAD:
            raise InputError(f"{name}: scan {k}: its {len(s.ranges)} angles differ from the geometry's "
                             f"{geometry.n_rays} (angle_min + i * angle_increment)")
    t = np.array([s.t for s in scans], dtype=np.float64)
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise InputError(f"{name}: scan stamps must be finite and >= 0 s")
    ns = np.round(t * 1e9).astype(np.int64)
    if np.any(np.diff(ns) <= 0):
        k = int(np.argmax(np.diff(ns) <= 0)) + 1
        raise InputError(f"{name}: scan stamps must increase strictly; scan {k} does not")
    return ns, base, offset


def _typestore(ros1: bool) -> Typestore:
    """Noetic (plus tf2_msgs/TFMessage, which it lacks) or Humble: both the core messages used."""
    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    return store


def _body_twist(ns: NDArray, base: NDArray) -> NDArray:
    """(T, 3) (vx, vy m/s in the base frame; wz rad/s) by central differences; zeros for T = 1."""
    if len(ns) < 2:
        return np.zeros((len(ns), 3))
    t = (ns - ns[0]) * 1e-9
    th = np.unwrap(base[:, 2])
    vx, vy, wz = np.gradient(base[:, 0], t), np.gradient(base[:, 1], t), np.gradient(th, t)
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    return np.column_stack([c * vx + s * vy, -s * vx + c * vy, wz])


def _build_messages(store: Typestore, ros1: bool, scans, ns: NDArray, base: NDArray, offset: NDArray,
                    geometry, names: dict[str, str], no_return: str) -> list[tuple[str, str, int, bytes]]:
    """Serialised ``(topic, msgtype, bag_ns, data)`` in time order."""
    T = store.types
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr

    def header(k: int, stamp: int, frame: str):
        time = T["builtin_interfaces/msg/Time"](sec=int(stamp // 10**9), nanosec=int(stamp % 10**9))
        hdr = T["std_msgs/msg/Header"]
        return hdr(seq=k, stamp=time, frame_id=frame) if ros1 else hdr(stamp=time, frame_id=frame)

    def vec(x: float, y: float, z: float = 0.0):
        return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def quat(yaw: float):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))

    def tf(k: int, stamp: int, parent: str, child: str, pose: NDArray):
        tr = T["geometry_msgs/msg/Transform"](translation=vec(pose[0], pose[1]), rotation=quat(pose[2]))
        one = T["geometry_msgs/msg/TransformStamped"](header=header(k, stamp, parent), child_frame_id=child,
                                                      transform=tr)
        return ser(T[TF_MESSAGE](transforms=[one]), TF_MESSAGE)

    def odometry(k: int, stamp: int, pose: NDArray, tw: NDArray):
        point = T["geometry_msgs/msg/Point"](x=float(pose[0]), y=float(pose[1]), z=0.0)
        p = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=point, orientation=quat(pose[2])), covariance=np.zeros(36))
        v = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vec(tw[0], tw[1]), angular=vec(0, 0, tw[2])),
            covariance=np.zeros(36))
        msg = T[ODOMETRY](header=header(k, stamp, names["world"]), child_frame_id=names["base"], pose=p, twist=v)
        return ser(msg, ODOMETRY)

    fill = {"inf": np.inf, "nan": np.nan, "max": geometry.range_max + 1.0}[no_return]
    scan_time = float(np.median(np.diff(ns))) * 1e-9 if len(ns) > 1 else 0.0

    def laser_scan(k: int, stamp: int, ranges: NDArray):
        r = np.where(np.isfinite(ranges), ranges, fill).astype(np.float32)
        msg = T[LASER_SCAN](header=header(k, stamp, names["laser"]), angle_min=geometry.angle_min,
                            angle_max=geometry.angle_max, angle_increment=geometry.angle_increment,
                            time_increment=0.0, scan_time=scan_time, range_min=geometry.range_min,
                            range_max=geometry.range_max, ranges=r, intensities=np.zeros(0, np.float32))
        return ser(msg, LASER_SCAN)

    out = [("/tf_static", TF_MESSAGE, int(ns[0]), tf(0, int(ns[0]), names["base"], names["laser"], offset))]
    for k, (stamp, pose, tw, s) in enumerate(zip(ns.tolist(), base, _body_twist(ns, base), scans)):
        out.append(("/tf", TF_MESSAGE, stamp, tf(k, stamp, names["world"], names["base"], pose)))
        out.append((names["odom"], ODOMETRY, stamp, odometry(k, stamp, pose, tw)))
        out.append((names["scan"], LASER_SCAN, stamp, laser_scan(k, stamp, np.asarray(s.ranges))))
    return out


def _write(inner: Path, store: Typestore, ros1: bool, fmt: str, messages) -> None:
    """Write serialised messages with rosbags (one connection per topic)."""
    if ros1:
        writer = Writer1(inner)
    else:
        plugin = StoragePlugin.MCAP if fmt == "ros2" else StoragePlugin.SQLITE3
        writer = Writer2(inner, version=8, storage_plugin=plugin)
    with writer:
        conns = {}
        for topic, msgtype, _, _ in messages:
            if topic in conns:
                continue
            static = topic == "/tf_static"
            if ros1:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store, latching=1 if static else None)
            else:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store,
                                                     offered_qos_profiles=[LATCHED_QOS] if static else [])
        for topic, _, stamp, data in messages:
            writer.write(conns[topic], stamp, data)
