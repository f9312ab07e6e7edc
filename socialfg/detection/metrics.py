r"""Detection metrics: average precision and peak F1 against the people visible in each scan.

Issue 3: "average precision at 0.3 m and 0.5 m association radius (per-frame Hungarian matching),
and peak F1, against the people that are visible in the scan". The caller decides who is visible
(e.g. hit by at least ``min_visible_rays`` rays) and passes their positions.

A frame is ``(det_pos (M, 2), det_score (M,), gt_pos (P, 2))``, metres, one frame of reference per
frame (world frame for :class:`~socialfg.types.Detections`).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from socialfg.errors import InputError, ShapeError
from socialfg.types import BoolArray, FloatArray

Frame = tuple[NDArray, NDArray, NDArray]

AP_RADII_M: Final = (0.3, 0.5)  # issue 3
F1_RADIUS_M: Final = 0.5  # issue 3 (= evaluation.match_radius_m)


def _as_points(name: str, a: NDArray) -> FloatArray:
    p = np.asarray(a, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 2))
    if p.ndim != 2 or p.shape[1] != 2:
        raise ShapeError(f"{name}: expected shape (N, 2), found {p.shape}")
    return p


def _adjacency(det_pos: FloatArray, gt_pos: FloatArray, radius_m: float) -> tuple[FloatArray, BoolArray]:
    """(M, P) distances and whether each pair may be matched (``d <= radius_m``)."""
    d = np.hypot(det_pos[:, None, 0] - gt_pos[None, :, 0], det_pos[:, None, 1] - gt_pos[None, :, 1])
    return d, d <= radius_m


def match_frame(det_pos: NDArray, gt_pos: NDArray, *, radius_m: float) -> BoolArray:
    """Which detections of one frame are true positives (Hungarian matching on distance).

    Pairs farther than ``radius_m`` cannot match. Among the matchings of maximum size the one with
    the smallest total distance is taken (an out-of-radius pair costs more than any matching of
    in-radius pairs, so the solver never trades a match away for distance).

    Args:
        det_pos: (M, 2) float64, metres.
        gt_pos: (P, 2) float64, metres.
        radius_m: association radius, metres.
    Returns:
        (M,) bool, True where the detection is matched to a ground-truth person.
    Raises:
        ShapeError: positions not (N, 2).
    """
    det_pos = _as_points("match_frame: det_pos", det_pos)
    gt_pos = _as_points("match_frame: gt_pos", gt_pos)
    tp = np.zeros(len(det_pos), dtype=bool)
    if len(det_pos) == 0 or len(gt_pos) == 0:
        return tp
    d, ok = _adjacency(det_pos, gt_pos, radius_m)
    if not ok.any():
        return tp
    big = (min(d.shape) + 1) * max(radius_m, 1.0)  # > the cost of any all-in-radius matching
    rows, cols = linear_sum_assignment(np.where(ok, d, big))
    good = ok[rows, cols]
    tp[rows[good]] = True
    return tp


def _exact_tp(det_pos: FloatArray, det_score: FloatArray, gt_pos: FloatArray, radius_m: float) -> BoolArray:
    """Per-detection TP increments such that every score prefix counts its exact matching size.

    Adding one detection raises the maximum matching size by 0 or 1, so labelling detection k
    (in descending score order) TP when the size grows gives, at every threshold, exactly the number
    of true positives a fresh Hungarian matching at that threshold would find. The size is
    recomputed only when the new detection has someone within the radius.
    """
    m = len(det_pos)
    tp = np.zeros(m, dtype=bool)
    if m == 0 or len(gt_pos) == 0:
        return tp
    _, ok = _adjacency(det_pos, gt_pos, radius_m)
    order = np.argsort(-det_score, kind="stable")
    ok = ok[order]
    size = 0
    cost = np.where(ok, 0.0, 1.0)
    for k in range(m):  # tens of detections per frame
        if not ok[k].any():
            continue
        rows, cols = linear_sum_assignment(cost[: k + 1])
        new = int(np.sum(ok[: k + 1][rows, cols]))
        if new > size:
            tp[order[k]] = True
            size = new
    return tp


def precision_recall(frames: Sequence[Frame], *, radius_m: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Precision and recall over all frames as the score threshold goes down.

    All detections of all frames are sorted by descending score; at threshold :math:`\tau` (keep
    ``score >= tau``) precision is :math:`TP/(TP+FP)` and recall :math:`TP / \sum_f P_f`.

    Choice: the matching is exact at every threshold, not done once on all detections (the common
    approximation): per frame, a detection counts as TP when it grows the maximum matching of the
    detections scored at least as high (:func:`_exact_tp`). Tied scores share one threshold (one
    point, after the whole tie group).

    Args:
        frames: ``(det_pos (M, 2), det_score (M,), gt_pos (P, 2))`` per frame, metres.
        radius_m: association radius, metres.
    Returns:
        precision: (n,) float64, one entry per distinct score, threshold descending.
        recall: (n,) float64, non-decreasing.
        thresholds: (n,) float64, descending distinct scores.
    Raises:
        ShapeError: malformed frames.
        InputError: no ground-truth person in any frame (recall undefined).
    """
    scores, labels, n_gt = [], [], 0
    for f, (det_pos, det_score, gt_pos) in enumerate(frames):
        det_pos = _as_points(f"precision_recall: frame {f} det_pos", det_pos)
        gt_pos = _as_points(f"precision_recall: frame {f} gt_pos", gt_pos)
        det_score = np.asarray(det_score, dtype=np.float64).reshape(-1)
        if det_score.shape != (len(det_pos),):
            raise ShapeError(f"precision_recall: frame {f}: expected {len(det_pos)} scores, found {det_score.shape}")
        scores.append(det_score)
        labels.append(_exact_tp(det_pos, det_score, gt_pos, radius_m))
        n_gt += len(gt_pos)
    if n_gt == 0:
        raise InputError(f"precision_recall: no ground-truth person in {len(frames)} frame(s); recall is undefined")
    score = np.concatenate(scores) if scores else np.zeros(0)
    tp = np.concatenate(labels) if labels else np.zeros(0, dtype=bool)
    order = np.argsort(-score, kind="stable")
    score, tp = score[order], tp[order]
    ctp = np.cumsum(tp)
    n_kept = np.arange(1, len(tp) + 1)
    last = np.r_[score[1:] != score[:-1], True] if len(score) else np.zeros(0, dtype=bool)
    precision = ctp[last] / n_kept[last]
    recall = ctp[last] / n_gt
    return precision.astype(np.float64), recall.astype(np.float64), score[last].astype(np.float64)


def average_precision(frames: Sequence[Frame], *, radius_m: float) -> float:
    r"""Area under the precision-recall curve with the monotone precision envelope.

    .. math:: AP = \sum_k (R_k - R_{k-1}) \, \max_{j \ge k} P_j, \qquad R_0 = 0

    (all-point interpolation as in PASCAL VOC 2010+ and DR-SPAAM's evaluation). No detections: 0.

    Args:
        frames: as for :func:`precision_recall`.
        radius_m: association radius, metres.
    Returns:
        AP in [0, 1].
    """
    precision, recall, _ = precision_recall(frames, radius_m=radius_m)
    if len(precision) == 0:
        return 0.0
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    step = np.diff(np.r_[0.0, recall])
    return float(np.sum(step * envelope))


def peak_f1(frames: Sequence[Frame], *, radius_m: float) -> tuple[float, float]:
    r"""Best :math:`F_1 = 2PR/(P+R)` over the score thresholds, and that threshold.

    Args:
        frames: as for :func:`precision_recall`.
        radius_m: association radius, metres.
    Returns:
        (best F1 in [0, 1], threshold: keep detections with ``score >=`` it). No detections, or none
        true: (0.0, the highest score or 1.0 when there is none).
    """
    precision, recall, thresholds = precision_recall(frames, radius_m=radius_m)
    if len(precision) == 0:
        return 0.0, 1.0
    denom = precision + recall
    f1 = np.where(denom > 0, 2.0 * precision * recall / np.where(denom > 0, denom, 1.0), 0.0)
    k = int(np.argmax(f1))
    return float(f1[k]), float(thresholds[k])


def detection_scores(frames: Sequence[Frame]) -> dict[str, float]:
    """The detection scores of ``summary.json`` (issue 3).

    Args:
        frames: as for :func:`precision_recall`.
    Returns:
        ``{"ap_0.3": AP at 0.3 m, "ap_0.5": AP at 0.5 m, "peak_f1": peak F1 at 0.5 m}``.
    """
    frames = list(frames)
    out = {f"ap_{r:g}": average_precision(frames, radius_m=r) for r in AP_RADII_M}
    out["peak_f1"] = peak_f1(frames, radius_m=F1_RADIUS_M)[0]
    return out
