"""Multi-target tracking of detected people: the paper's Vanilla-MOT (constant-acceleration
Kalman filter, Hungarian assignment) plus MOT metrics and track files.

Roles (Stone Soup-like): :mod:`.base` (the ``Tracker`` protocol), :mod:`.kalman` (motion models,
predict/update), :mod:`.association` (gated Hungarian), :mod:`.vanilla` (the tracker composed of
them), :mod:`.metrics` (``motmetrics`` scoring), :mod:`.io` (MOT text and Parquet).
"""
from socialfg.tracking.association import associate, cost_matrix
from socialfg.tracking.base import Tracker
from socialfg.tracking.io import (
    read_mot_tracks,
    read_parquet_tracks,
    tracks_table,
    write_mot_tracks,
    write_parquet_tracks,
)
from socialfg.tracking.kalman import MotionModel, mahalanobis_sq, predict, update
from socialfg.tracking.metrics import MATCH_RADIUS_M, MotScorer
from socialfg.tracking.vanilla import VanillaMOT

__all__ = [
    "MATCH_RADIUS_M", "MotScorer", "MotionModel", "Tracker", "VanillaMOT", "associate",
    "cost_matrix", "mahalanobis_sq", "predict", "read_mot_tracks", "read_parquet_tracks",
    "tracks_table", "update", "write_mot_tracks", "write_parquet_tracks",
]
