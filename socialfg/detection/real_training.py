"""Training points of the learned detector from real annotated scans (``leg_tracker`` bags).

Labels from the annotation rule (:mod:`socialfg.evaluation.real_scans`): inside the annotated region
(the sector in front of the scanner, within 5 m) every leg cluster is the person's; outside it
nobody was annotated and the recording was made with the person alone in view. So:

- *person*: a return within ``LEG_POINT_RADIUS_M`` of an annotated leg centre; its offset target
  is the person's centre (mean of the legs) minus the point, in the point's polar frame, as for
  simulated scans;
- *ignored*: any other return inside the annotated region (clusters of < 3 points the annotation
  skipped, edges of the legs) or within ``IGNORE_NEAR_PERSON_M`` of the person;
- *background*: every return outside the annotated region (furniture, walls, door frames: the
  negatives a simulator lacks).

Only the training bags (``TRAIN_BAGS``) may be given to training; the validation bags are scored.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from socialfg.config import DetectionConfig
from socialfg.detection.cutouts import point_xy, scan_cutouts, to_polar_frame

LEG_POINT_RADIUS_M = 0.15  # an annotated leg centre is the mean of its cluster; a leg is ~0.12 m wide
IGNORE_NEAR_PERSON_M = 0.6  # returns this close to the person are neither person nor background


def real_scan_points(ann, cfg: DetectionConfig, *, temporal: bool = False) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Cutouts and labels of every return of the annotated scans of one bag.

    Args:
        ann: :class:`socialfg.evaluation.real_scans.AnnotatedScans` of a *training* bag.
        cfg: detection config (cutout settings).
        temporal: two-channel cutouts with each scan's previous scan (``ann.previous``, see
            :func:`socialfg.evaluation.real_scans.with_previous_scans`).
    Returns:
        cut (N, cutout_points) float32 (temporal: (N, 2, cutout_points)); label (N,) bool; offset (N, 2) float32 m;
        scan_index (N,) int64 (which annotated scan each point is from). Ignored points are left out.
    """
    cuts, labels, offsets, scan_idx = [], [], [], []
    if temporal and ann.previous is None:
        raise ValueError(f"real_scan_points: {ann.name} has no previous scans (with_previous_scans)")
    for k, (scan, legs, person) in enumerate(zip(ann.scans, ann.legs, ann.person)):
        idx, cut = scan_cutouts(scan, cfg, previous=ann.previous[k] if temporal else None)
        if len(idx) == 0:
            continue
        xy = point_xy(scan.angles, scan.ranges, idx)  # laser frame (the scanner stood still)
        d_leg = np.min(np.linalg.norm(xy[:, None] - legs[None], axis=-1), axis=1)
        d_person = np.linalg.norm(xy - person, axis=1)
        label = d_leg <= LEG_POINT_RADIUS_M
        ignore = ~label & (ann.annotated_region(xy) | (d_person <= IGNORE_NEAR_PERSON_M))
        keep = ~ignore
        off = np.zeros((len(idx), 2), dtype=np.float32)
        off[label] = to_polar_frame(person - xy[label], scan.angles[idx[label]]).astype(np.float32)
        cuts.append(cut[keep])
        labels.append(label[keep])
        offsets.append(off[keep])
        scan_idx.append(np.full(int(keep.sum()), k, dtype=np.int64))
    if not cuts:
        n = (2, cfg.cutout_points) if temporal else (cfg.cutout_points,)
        return np.zeros((0, *n), np.float32), np.zeros(0, bool), np.zeros((0, 2), np.float32), np.zeros(0, np.int64)
    return np.concatenate(cuts), np.concatenate(labels), np.concatenate(offsets), np.concatenate(scan_idx)


def mirrored(cut: NDArray, offset: NDArray) -> tuple[NDArray, NDArray]:
    """The same points seen in a mirror: the cutout reversed, the across-ray offset negated.

    Choice: the only augmentation of the real points. Legs, chairs and walls look the same
    mirrored, and two recordings of a room give a few hundred scans of a few dozen objects: the
    mirror doubles the views the network sees of each, so it learns less of one room's layout."""
    return cut[..., ::-1].copy(), offset * np.array([1.0, -1.0], dtype=offset.dtype)


def real_training_data(anns: Sequence, cfg: DetectionConfig, *, mirror: bool = True,
                       temporal: bool = False) -> tuple[NDArray, NDArray, NDArray, dict]:
    """:func:`real_scan_points` of several training bags, concatenated (with ``mirror``, each point
    also mirrored, :func:`mirrored`); ``meta`` has per point the bag (``bag``) and a global scan
    index (``scan_index``), and the bags' names."""
    cuts, labels, offsets, bag, scans = [], [], [], [], []
    base = 0
    for b, ann in enumerate(anns):
        c, lab, off, si = real_scan_points(ann, cfg, temporal=temporal)
        if mirror:
            mc, mo = mirrored(c, off)
            c, lab, off, si = np.concatenate([c, mc]), np.concatenate([lab, lab]), np.concatenate([off, mo]), np.concatenate([si, si])
        cuts.append(c)
        labels.append(lab)
        offsets.append(off)
        bag.append(np.full(len(c), b, dtype=np.int64))
        scans.append(si + base)
        base += len(ann)
    meta = {"bag": np.concatenate(bag), "scan_index": np.concatenate(scans), "bags": [a.name for a in anns],
            "n_scans": base}
    return np.concatenate(cuts), np.concatenate(labels), np.concatenate(offsets), meta
