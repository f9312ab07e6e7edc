"""Building blocks for reading ROS bags with ``rosbags``: opening, messages, SE(2) poses and tf.

:func:`socialfg.io.bags.read_bag` assembles a :class:`~socialfg.io.bags.Recording` from these.
Every failure inside rosbags is re-raised as a one-line :class:`DataFormatError` naming the file;
nothing here prints. Poses are ``(x, y, theta)``: metres, metres, radians.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from socialfg.errors import DataFormatError, InputError, SocialfgError
from socialfg.geometry import wrap_angle

log = logging.getLogger(__name__)

TF_TYPES: Final = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
TF_TOPIC: Final = "/tf"
TF_STATIC_TOPIC: Final = "/tf_static"
ROS2_STORAGE_SUFFIXES: Final = (".mcap", ".db3")


# --- SE(2) -------------------------------------------------------------------------------------

def se2_compose(a: NDArray, b: NDArray) -> NDArray:
    """Pose ``b`` given in frame ``a``, expressed in ``a``'s parent: ``a ∘ b``.

    Args:
        a, b: (..., 3) float64 poses (x, y m; theta rad); broadcast against each other.
    Returns:
        (..., 3) float64, theta wrapped to (-pi, pi].
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack(np.broadcast_arrays(x, y, wrap_angle(a[..., 2] + b[..., 2])), axis=-1)


def se2_inverse(a: NDArray) -> NDArray:
    """(..., 3) inverse poses: ``se2_compose(a, se2_inverse(a))`` is the identity."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad, about z) of a unit quaternion; roll and pitch are dropped (a planar robot)."""
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def pose_from_ros(position, orientation) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of a ROS Point/Vector3 and Quaternion pair."""
    o = orientation
    return float(position.x), float(position.y), yaw_from_quaternion(o.x, o.y, o.z, o.w)


def interpolate_poses(ns: NDArray, poses: NDArray, ns_query: NDArray) -> tuple[NDArray, int]:
    """Poses at query times: linear in x and y, shortest arc in theta, clamped at both ends.

    Args:
        ns: (M,) int64 sorted stamps, nanoseconds.
        poses: (M, 3) float64 poses at ``ns``.
        ns_query: (T,) int64 stamps, nanoseconds.
    Returns:
        (T, 3) float64 poses, and how many queries fell outside ``[ns[0], ns[-1]]``.

    Choice: a query outside the stamped range takes the nearest pose (no extrapolation): a
    recording usually starts odometry a few ms after the first scan, and extrapolating a velocity
    over a gap of unknown length is worse than holding still.
    """
    ns, q = np.asarray(ns, dtype=np.int64), np.asarray(ns_query, dtype=np.int64)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    outside = int(np.count_nonzero((q < ns[0]) | (q > ns[-1])))
    if len(ns) == 1:
        return np.repeat(poses, len(q), axis=0), outside
    hi = np.clip(np.searchsorted(ns, q, side="right"), 1, len(ns) - 1)
    lo = hi - 1
    # int64 differences first: float64 seconds since 1970 keep only ~0.1 us.
    span = (ns[hi] - ns[lo]).astype(np.float64)
    w = np.clip((q - ns[lo]).astype(np.float64) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    p0, p1 = poses[lo], poses[hi]
    xy = p0[:, :2] + w[:, None] * (p1[:, :2] - p0[:, :2])
    th = wrap_angle(p0[:, 2] + w * wrap_angle(p1[:, 2] - p0[:, 2]))
    return np.column_stack([xy, th]), outside


def stamp_ns(header, bag_ns: int) -> int:
    """Header stamp in nanoseconds; the bag's receive time when the stamp is zero (unset)."""
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns != 0 else int(bag_ns)


def frame_name(frame_id: str) -> str:
    """A tf frame id without the ROS1 leading slash (``/odom`` and ``odom`` are one frame)."""
    return frame_id.strip().lstrip("/")


# --- opening a bag -----------------------------------------------------------------------------

def _one_line(exc: BaseException) -> str:
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= 300 else text[:297] + "..."


@contextmanager
def rosbags_errors(name: str, what: str, error: type[InputError] = DataFormatError) -> Iterator[None]:
    """Re-raise anything rosbags (or the storage beneath it) throws as one ``error`` line.

    Choice: rosbags raises its own errors, but a truncated or random file also surfaces as
    ``struct.error``, ``KeyError``, ``sqlite3.DatabaseError``, decompression errors and more, so
    the net is every ``Exception``; it is cast only around rosbags calls, never around our logic.
    """
    try:
        yield
    except SocialfgError:
        raise
    except Exception as exc:
        raise error(f"{name}: {what}: {_one_line(exc)}") from exc


def resolve_bag_path(path: str | os.PathLike) -> Path:
    """The path rosbags opens: a ``.bag`` file, a ROS2 bag folder, or a bare ``.mcap``/``.db3``.

    Accepts the folder, its ``metadata.yaml`` or a storage file in it (then the folder, so that
    every storage file of a split bag is read); a storage file without ``metadata.yaml`` is read
    on its own.

    Raises:
        InputError: the path does not exist. DataFormatError: it is not a bag by its name.
    """
    p, name = Path(path), str(path)
    if not p.exists():
        raise InputError(f"{name}: no such file or folder")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return p
        storages = [c for c in sorted(p.iterdir()) if c.suffix in ROS2_STORAGE_SUFFIXES]
        if len(storages) == 1:
            return storages[0]
        raise DataFormatError(f"{name}: not a ROS2 bag folder: no metadata.yaml and "
                              f"{len(storages)} .mcap/.db3 files (expected 1)")
    if p.suffix == ".bag":
        return p
    if p.name == "metadata.yaml":
        return p.parent
    if p.suffix in ROS2_STORAGE_SUFFIXES:
        return p.parent if (p.parent / "metadata.yaml").is_file() else p
    raise DataFormatError(f"{name}: not a bag: expected a ROS1 .bag file or a ROS2 bag folder "
                          f"(or its metadata.yaml, .mcap or .db3), found suffix {p.suffix!r}")


@contextmanager
def open_bag(path: str | os.PathLike) -> Iterator[AnyReader]:
    """An open ``AnyReader`` on the bag at ``path`` (see :func:`resolve_bag_path`).

    Raises:
        InputError: missing path. DataFormatError: unreadable, truncated or corrupted bag.
    """
    name = str(path)
    p = resolve_bag_path(path)
    # ROS1 bags embed their definitions; a ROS2 bag without any falls back to Humble.
    store = None if p.suffix == ".bag" else get_typestore(Stores.ROS2_HUMBLE)
    with rosbags_errors(name, "cannot open bag"):
        reader = AnyReader([p], default_typestore=store)
        reader.open()
    try:
        yield reader
    finally:
        with suppress(Exception):
            reader.close()


def topic_types(reader: AnyReader, name: str) -> dict[str, str]:
    """Topic -> message type (``"mixed"`` where one topic carries several types)."""
    with rosbags_errors(name, "cannot list topics"):
        return {t: (info.msgtype or "mixed") for t, info in sorted(reader.topics.items())}


def find_topic(topics: dict[str, str], topic: str, msgtypes: Sequence[str], *, name: str,
               role: str) -> str:
    """The bag's spelling of ``topic`` (with or without its leading slash), checked for type.

    Raises:
        InputError: no such topic (lists the topics of the wanted type), or another type.
    """
    for cand in (topic, "/" + topic.lstrip("/"), topic.lstrip("/")):
        if cand in topics:
            if topics[cand] not in msgtypes:
                raise InputError(f"{name}: {role} topic {cand!r} has type {topics[cand]}, "
                                 f"expected {' or '.join(msgtypes)}")
            return cand
    have = [t for t, ty in topics.items() if ty in msgtypes]
    raise InputError(f"{name}: no {role} topic {topic!r}; {' or '.join(msgtypes)} topics in the "
                     f"bag: {', '.join(have) if have else 'none'}")


def iter_messages(reader: AnyReader, topic: str, *, name: str) -> Iterator[tuple[int, object]]:
    """``(bag_ns, message)`` of one topic in bag-time order, rosbags errors wrapped."""
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        return
    with rosbags_errors(name, f"cannot read topic {topic}"):
        stream = reader.messages(connections=conns)
    while True:
        with rosbags_errors(name, f"cannot read topic {topic}"):
            item = next(stream, None)
            if item is None:
                return
            conn, bag_ns, raw = item
            msg = reader.deserialize(raw, conn.msgtype)
        yield bag_ns, msg


# --- tf ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TfEdge:
    """One tf edge: the pose of a child frame in its parent frame over time.

    Attributes:
        parent: the parent frame (no leading slash).
        ns: (M,) int64 sorted stamps, nanoseconds (M = 1 for a static transform).
        poses: (M, 3) float64 child pose in the parent frame (x, y m; theta rad).
        static: whether it came from ``/tf_static``.
    """

    parent: str
    ns: NDArray
    poses: NDArray
    static: bool


class TfTree:
    """The tf tree of a bag projected onto the plane; looks up chains of any length."""

    def __init__(self, edges: dict[str, TfEdge]) -> None:
        self.edges = edges  # child frame -> edge to its parent

    def frames(self) -> list[str]:
        """Every frame named in the tree, sorted."""
        return sorted(set(self.edges) | {e.parent for e in self.edges.values()})

    def _up(self, frame: str) -> list[str]:
        """``frame`` and its ancestors up to the root (a cycle stops the walk)."""
        path = [frame]
        while path[-1] in self.edges and self.edges[path[-1]].parent not in path:
            path.append(self.edges[path[-1]].parent)
        return path

    def _from_ancestor(self, path: list[str], ns: NDArray) -> tuple[NDArray, int]:
        """(T, 3) pose of ``path[0]`` in ``path[-1]`` (its ancestor), composed edge by edge."""
        acc, outside = np.zeros((len(ns), 3)), 0
        for child in reversed(path[:-1]):
            e = self.edges[child]
            pose, out = interpolate_poses(e.ns, e.poses, ns)
            acc, outside = se2_compose(acc, pose), max(outside, 0 if e.static else out)
        return acc, outside

    def lookup(self, target: str, source: str, ns: NDArray) -> tuple[NDArray, int] | None:
        """Pose of frame ``source`` in frame ``target`` at each stamp, or None without a chain.

        Args:
            target, source: frame ids (no leading slash).
            ns: (T,) int64 stamps, nanoseconds.
        Returns:
            (T, 3) float64 poses, and the most stamps any dynamic edge had to clamp.
        """
        up_t, up_s = self._up(target), self._up(source)
        common = next((f for f in up_t if f in set(up_s)), None)
        if common is None:
            return None
        t_pose, out_t = self._from_ancestor(up_t[: up_t.index(common) + 1], ns)
        s_pose, out_s = self._from_ancestor(up_s[: up_s.index(common) + 1], ns)
        return se2_compose(se2_inverse(t_pose), s_pose), max(out_t, out_s)


def read_tf(reader: AnyReader, topics: dict[str, str], *, name: str, dynamic: bool) -> TfTree:
    """The planar tf tree from ``/tf_static`` and, when ``dynamic``, ``/tf``.

    Choice: a child frame keeps the parent it was first given (tf forbids two parents); a static
    edge wins over a dynamic one of the same child; for a repeated static edge the last wins.
    """
    static: dict[str, tuple[str, tuple[float, float, float]]] = {}
    series: dict[str, tuple[str, list[int], list[tuple[float, float, float]]]] = {}
    names = [(TF_STATIC_TOPIC, True)] + ([(TF_TOPIC, False)] if dynamic else [])
    for topic, is_static in names:
        spelled = next((c for c in (topic, topic.lstrip("/")) if topics.get(c) in TF_TYPES), None)
        if spelled is None:
            continue
        for bag_ns, msg in iter_messages(reader, spelled, name=name):
            for tr in msg.transforms:
                parent, child = frame_name(tr.header.frame_id), frame_name(tr.child_frame_id)
                pose = pose_from_ros(tr.transform.translation, tr.transform.rotation)
                if is_static:
                    static[child] = (parent, pose)
                elif child not in static:
                    entry = series.setdefault(child, (parent, [], []))
                    if entry[0] == parent:
                        entry[1].append(stamp_ns(tr.header, bag_ns))
                        entry[2].append(pose)
    edges = {c: TfEdge(p, np.zeros(1, np.int64), np.array([pose]), True) for c, (p, pose) in static.items()}
    for child, (parent, ns, poses) in series.items():
        order = np.argsort(np.asarray(ns, dtype=np.int64), kind="stable")
        edges[child] = TfEdge(parent, np.asarray(ns, np.int64)[order], np.asarray(poses)[order], False)
    return TfTree(edges)
