"""The detector interface and the non-maximum suppression shared by the scan-based detectors.

A detector turns one :class:`~socialfg.types.Scan` into :class:`~socialfg.types.Detections`
(paper §Implementation Details: DR-SPAAM "detects persons (legs) in 2D range data sequences").
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import ShapeError
from socialfg.types import Detections, IntArray, Scan


class Detector(Protocol):
    r"""A person detector working on LiDAR scans only.

    Contract:
        - It never reads ``scan.hit_agent`` (ground truth); only the ``oracle`` detector may, and it
          does not implement this protocol (it also needs the true positions).
        - ``detect`` returns :class:`~socialfg.types.Detections` in the world frame with
          ``vel`` = zeros (the tracker estimates velocities), ``cov`` = :math:`\sigma^2 I` (position
          uncertainty, one constant per detector, m²), ``score`` in [0, 1] and ``track_id`` = -1.
        - ``reset`` forgets any state kept across scans (e.g. DR-SPAAM's temporal memory); it is
          called between robots and sequences. Stateless detectors do nothing.
    """

    def reset(self) -> None:
        """Forget the state carried over from earlier scans."""
        ...

    def detect(self, scan: Scan) -> Detections:
        """People in ``scan``.

        Raises:
            ShapeError: NaN, negative or ``-inf`` ranges (:func:`~socialfg.detection.validate.check_scan`).
        """
        ...


def nms(pos: NDArray, score: NDArray, *, radius_m: float) -> IntArray:
    """Greedy non-maximum suppression: keep the best-scored detection, drop all within ``radius_m``.

    Ties in score keep the earlier detection (stable order). Distances are Euclidean, strict
    (``d < radius_m`` suppresses).

    Args:
        pos: (M, 2) float64, metres.
        score: (M,) float64.
        radius_m: suppression radius, metres.
    Returns:
        (K,) int64 indices of the kept detections, best score first.
    Raises:
        ShapeError: ``pos`` not (M, 2) or ``score`` not (M,).
    """
    pos = np.asarray(pos, dtype=np.float64)
    score = np.asarray(score, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or score.shape != (len(pos),):
        raise ShapeError(f"nms: expected pos (M, 2) and score (M,), found {pos.shape} and {score.shape}")
    order = np.argsort(-score, kind="stable")
    if len(order) <= 1:
        return order.astype(np.int64)
    p = pos[order]
    d2 = np.sum((p[:, None, :] - p[None, :, :]) ** 2, axis=-1)
    close = d2 < radius_m * radius_m
    alive = np.ones(len(order), dtype=bool)
    keep = []
    for i in range(len(order)):  # M is small (tens); each pass is one vector operation
        if not alive[i]:
            continue
        keep.append(i)
        alive &= ~close[i]
    return order[np.asarray(keep, dtype=np.int64)].astype(np.int64)
