"""Person detection from a 2-D scan: ``oracle`` (reads ground truth), ``geometric``, ``learned``;
:mod:`.background` rejects detections on static returns (furniture) of recorded scans.

torch is imported only when the learned detector is built.
"""
from __future__ import annotations

from socialfg.config import DetectionConfig
from socialfg.detection.background import (StaticReturnMap, reject_background, reject_background_sequence,
                                           static_points)
from socialfg.detection.base import Detector, nms
from socialfg.detection.geometric import GeometricDetector
from socialfg.detection.metrics import (average_precision, detection_scores, match_frame, peak_f1,
                                        precision_recall)
from socialfg.detection.oracle import oracle_detections
from socialfg.detection.validate import check_scan


def make_detector(cfg: DetectionConfig):
    """The scan-based detector named by ``cfg.detector`` (``geometric`` or ``learned``).

    Raises:
        InputError: for ``oracle`` (it needs the ground truth, see :func:`oracle_detections`) or an
            unknown name.
    """
    from socialfg.errors import InputError

    if cfg.detector == "geometric":
        return GeometricDetector(cfg)
    if cfg.detector == "learned":
        from socialfg.detection.learned import LearnedDetector

        return LearnedDetector(cfg)
    raise InputError(f"detection.detector: no scan-based detector named {cfg.detector!r} "
                     "(choose geometric or learned; oracle reads the ground truth)")


__all__ = ["Detector", "GeometricDetector", "StaticReturnMap", "average_precision", "check_scan",
           "detection_scores", "make_detector", "match_frame", "nms", "oracle_detections", "peak_f1",
           "precision_recall", "reject_background", "reject_background_sequence", "static_points"]
