"""Real LiDAR scans with an annotated person (``leg_tracker`` bags): reading and scoring.

The annotated bags of Leigh et al. (ICRA 2015; ``data/real-scans/leg_tracker/SOURCES.md``) hold,
per annotated scan, a ``sensor_msgs/LaserScan`` and a ``geometry_msgs/PoseArray`` of the walking
person's leg clusters (laser frame). The annotation rule of that repository: every cluster of >= 3
points inside a sector in front of the scanner (-15..+15 deg; positive_4: -15..+10 deg) and within
5 m is a leg of the person; outside the sector nobody is annotated. So a detection that is not the
person is, as far as the annotation says, a false positive ("other detection").

This is ground truth: it belongs to evaluation and to training (:mod:`socialfg.detection.real_training`),
never to the robot side.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import DataFormatError
from socialfg.io.bag_read import open_bag, topic_types
from socialfg.io.bags import read_bag
from socialfg.types import Scan

SCAN_TOPIC = "/training_scan"
LEGS_TOPIC = "/leg_cluster_positions"
FOUND_RADIUS_M = 0.5  # the person is found by a detection within this of the mean of its legs
ANNOTATED_RANGE_M = 5.0
# The annotation sector of each bag (degrees, laser frame), as the repository's launch files say.
SECTORS_DEG = {"positive_4": (-15.0, 10.0)}
DEFAULT_SECTOR_DEG = (-15.0, 15.0)
# Which annotated bags train and which validate (one of each scanner in each part): chosen before
# any result was looked at; positive_4 and positive_7 are never used to train or tune.
TRAIN_BAGS = ("positive_3", "positive_6")
VALIDATION_BAGS = ("positive_4", "positive_7")
FULL_BAG_TOPIC = {"positive_3": "right_scan", "positive_4": "right_scan", "positive_5": "right_scan",
                  "positive_6": "/rear_scan", "positive_7": "/rear_scan"}


@dataclass(frozen=True)
class AnnotatedScans:
    """The annotated scans of one bag.

    Attributes:
        name: the recording's name (``positive_3``; ``_extracted`` dropped).
        scans: the LaserScans (laser frame = world frame: the scanner stood still).
        stamp_ns: (N,) int64 header stamps of the scans (they match the full recording's).
        legs: per scan, (L, 2) float64 annotated leg positions, laser frame.
        person: (N, 2) float64 the person's position per scan: the mean of its legs.
        sector_deg: the annotation sector (lo, hi), degrees, laser frame.
    """

    name: str
    scans: list[Scan]
    stamp_ns: NDArray
    legs: list[NDArray]
    person: NDArray
    sector_deg: tuple[float, float]
    previous: list[Scan] | None = None  # each annotated scan's previous scan in the full recording

    def __len__(self) -> int:
        return len(self.scans)

    def annotated_region(self, xy: NDArray) -> NDArray:
        """(K,) bool: points inside the sector and within ``ANNOTATED_RANGE_M``: the part of the
        scan where every leg cluster was annotated (outside it nobody was)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ang = np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))
        lo, hi = self.sector_deg
        return (ang >= lo) & (ang <= hi) & (np.hypot(xy[:, 0], xy[:, 1]) <= ANNOTATED_RANGE_M)


def recording_name(path: str | Path) -> str:
    """``positive_3`` for ``.../positive_3_extracted.bag`` or ``.../positive_3.bag``."""
    return Path(path).name.removesuffix(".bag").removesuffix("_extracted")


def read_annotated_bag(path: str | Path, *, scan_topic: str = SCAN_TOPIC, legs_topic: str = LEGS_TOPIC,
                       sector_deg: tuple[float, float] | None = None) -> AnnotatedScans:
    """Read an annotated ``*_extracted.bag``: scans and the person's legs.

    Choice: each PoseArray is paired with the LaserScan that follows it in bag order (the PoseArray
    stamps are 0; the extraction wrote the annotation, then its scan). A scan without annotation
    before it, or an annotation without legs, is dropped.

    Raises:
        InputError / DataFormatError: unreadable bag, missing topic, or no annotated scan.
    """
    name = str(path)
    rec = read_bag(path, scan_topic=scan_topic)
    order: list[tuple[str, object]] = []
    with open_bag(path) as reader:
        topics = topic_types(reader, name)
        if legs_topic not in topics:
            raise DataFormatError(f"{name}: no topic {legs_topic!r} (topics: {', '.join(sorted(topics))})")
        conns = [c for c in reader.connections if c.topic in (scan_topic, legs_topic)]
        for con, _, raw in reader.messages(connections=conns):
            if con.topic == legs_topic:
                msg = reader.deserialize(raw, con.msgtype)
                order.append(("legs", np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=np.float64)
                                      .reshape(-1, 2)))
            else:
                order.append(("scan", None))
    scans, legs, stamps = [], [], []
    pending: NDArray | None = None
    k = 0
    stamp_ns = stamps_ns(rec.scans)
    for kind, val in order:
        if kind == "legs":
            pending = val
            continue
        if pending is not None and len(pending):
            scans.append(rec.scans[k])
            legs.append(pending)
            stamps.append(stamp_ns[k])
        pending = None
        k += 1
    if not scans:
        raise DataFormatError(f"{name}: no scan with annotated legs on {legs_topic!r}")
    rname = recording_name(path)
    sector = sector_deg or SECTORS_DEG.get(rname, DEFAULT_SECTOR_DEG)
    person = np.array([lg.mean(axis=0) for lg in legs])
    return AnnotatedScans(rname, scans, np.asarray(stamps, dtype=np.int64), legs, person, sector)


@dataclass(frozen=True)
class RealScanScore:
    """Detections (or tracks) against one annotated person per scan.

    Attributes:
        scans: annotated scans scored.
        recall: fraction of them with a detection within ``FOUND_RADIUS_M`` of the person.
        other_per_scan: detections per scan that are not the person (all but the nearest one
            within the radius): false positives as far as the annotation says.
        other_in_sector_per_scan: of those, the ones inside the annotated region (a second
            detection on the person's other leg lands here).
    """

    scans: int
    recall: float
    other_per_scan: float
    other_in_sector_per_scan: float

    def as_dict(self) -> dict[str, float | int]:
        return {"scans": self.scans, "recall": self.recall, "other_per_scan": self.other_per_scan,
                "other_in_sector_per_scan": self.other_in_sector_per_scan}


def score_positions(ann: AnnotatedScans, positions: Sequence[NDArray], *,
                    radius_m: float = FOUND_RADIUS_M) -> RealScanScore:
    """Score per-scan positions (laser frame; detections or confirmed tracks) against the person.

    Args:
        ann: the annotated scans.
        positions: one (M, 2) array per annotated scan.
    """
    if len(positions) != len(ann):
        raise ValueError(f"score_positions: {len(positions)} position sets for {len(ann)} annotated scans")
    found = other = in_sector = 0
    for person, pos in zip(ann.person, positions):
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        keep = np.ones(len(pos), dtype=bool)
        if len(pos):
            d = np.hypot(*(pos - person).T)
            j = int(np.argmin(d))
            if d[j] <= radius_m:
                found += 1
                keep[j] = False
        other += int(keep.sum())
        in_sector += int(ann.annotated_region(pos[keep]).sum())
    n = len(ann)
    return RealScanScore(n, found / n, other / n, in_sector / n)


def stamps_ns(scans: Sequence[Scan]) -> NDArray:
    """(T,) int64 nanosecond stamps of scans (their ``t`` as the LaserScan header held it)."""
    return np.round(np.array([s.t for s in scans], dtype=np.float64) * 1e9).astype(np.int64)


def matched_scans(ann: AnnotatedScans, scans: Sequence[Scan]) -> tuple[NDArray, NDArray]:
    """The annotated scans that ``scans`` (a recording, possibly cut short) holds, by stamp:
    (K,) int64 indices into ``ann`` and the (K,) int64 indices into ``scans`` of the same scans."""
    where = {int(v): i for i, v in enumerate(stamps_ns(scans))}
    rows = [(k, where[int(v)]) for k, v in enumerate(ann.stamp_ns) if int(v) in where]
    k, i = (np.array(v, dtype=np.int64) for v in zip(*rows)) if rows else (np.zeros(0, np.int64),) * 2
    return k, i


def recording_index(ann: AnnotatedScans, scans: Sequence[Scan]) -> NDArray:
    """(N,) int64: the index in ``scans`` (the full recording) of each annotated scan, by stamp.

    Raises:
        DataFormatError: an annotated scan is not in the recording.
    """
    k, idx = matched_scans(ann, scans)
    if len(k) < len(ann):
        raise DataFormatError(f"{ann.name}: {len(ann) - len(k)} annotated scans are not in the recording given")
    return idx


def with_previous_scans(ann: AnnotatedScans, scans: Sequence[Scan]) -> AnnotatedScans:
    """``ann`` with ``previous``: each annotated scan's predecessor in the full recording ``scans``
    (the first scan of the recording is its own)."""
    idx = recording_index(ann, scans)
    return replace(ann, previous=[scans[max(0, int(i) - 1)] for i in idx])


def annotated_detections(detector, ann: AnnotatedScans, *, recording: Sequence[Scan] | None = None) -> list:
    """Run a detector (reset first); its :class:`~socialfg.types.Detections` on each annotated scan.
    With ``recording`` (the full bag's scans) the detector sees every scan in order and the annotated
    ones are picked by stamp (what a memory or a temporal detector needs); without, it sees the
    annotated scans one after the other."""
    detector.reset()
    if recording is None:
        return [detector.detect(scan) for scan in ann.scans]
    idx = recording_index(ann, recording)
    keep = set(idx.tolist())
    by = {}
    for i, scan in enumerate(recording):
        d = detector.detect(scan)
        if i in keep:
            by[i] = d
    return [by[int(i)] for i in idx]


def detection_positions(detector, ann: AnnotatedScans, *, threshold: float,
                        recording: Sequence[Scan] | None = None) -> list[NDArray]:
    """:func:`annotated_detections`, keeping the detections scoring at least ``threshold``."""
    return [d.pos[d.score >= threshold] for d in annotated_detections(detector, ann, recording=recording)]


def real_bag_paths(root: str | Path) -> dict[str, Path]:
    """The annotated bags under ``root`` by recording name (``positive_3`` -> its ``_extracted.bag``)."""
    root = Path(root)
    return {recording_name(p): p for p in sorted(root.glob("*_extracted.bag"))}


__all__ = ["AnnotatedScans", "RealScanScore", "read_annotated_bag", "score_positions", "detection_positions",
           "recording_index", "with_previous_scans", "stamps_ns", "matched_scans", "annotated_detections",
           "real_bag_paths", "recording_name", "TRAIN_BAGS", "VALIDATION_BAGS", "FULL_BAG_TOPIC"]
