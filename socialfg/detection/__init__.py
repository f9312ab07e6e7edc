"""Person detection from a scan. Only ``oracle`` so far (provisional: it reads the ground truth)."""
from socialfg.detection.oracle import oracle_detections

__all__ = ["oracle_detections"]
