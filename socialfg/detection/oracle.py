"""The ``oracle`` detector: the people the scan really hit, with simulated sensor noise.

This is the only place outside the evaluation where ground truth reaches the robot: it reads
``Scan.hit_agent`` (which person each ray hit) and the true positions and velocities of those
people. It stands in for a real LiDAR person detector (DR-SPAAM in the paper) until one exists,
and stays afterwards for ablations. Its identities (``track_id`` = true agent id) replace a tracker.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from socialfg.config import DetectionConfig
from socialfg.types import Detections, Scan


def oracle_detections(
    scan: Scan,
    agent_id: NDArray,
    pos: NDArray,
    vel: NDArray,
    *,
    cfg: DetectionConfig,
    rng: np.random.Generator,
) -> Detections:
    """People hit by at least ``cfg.min_visible_rays`` rays, with Gaussian position/velocity noise.

    Choice: the paper's detector is trained to fire on legs; a person whose legs return fewer than
    ``min_visible_rays`` points (default 3) is taken as missed. The score grows with the number of
    rays that hit the person (saturating at 10 rays).

    Args:
        scan: the scan; its ``hit_agent`` (ground truth) decides who is detected.
        agent_id: (P,) int64 ids of the people present at the scan time (robot excluded).
        pos: (P, 2) float64, metres, world frame, their true positions.
        vel: (P, 2) float64, m/s, world frame, their true velocities.
        cfg: detection config (threshold and noise levels).
        rng: randomness for the noise.
    Returns:
        Detections with ``track_id`` = the true agent ids.
    """
    ids, counts = np.unique(scan.hit_agent[scan.hit_agent >= 0], return_counts=True)
    keep = ids[counts >= cfg.min_visible_rays]
    n_hits = counts[counts >= cfg.min_visible_rays]
    agent_id = np.asarray(agent_id, dtype=np.int64)
    order = np.argsort(agent_id)
    loc = np.searchsorted(agent_id[order], keep)
    valid = (loc < len(agent_id)) & (agent_id[order][np.minimum(loc, len(agent_id) - 1)] == keep)
    rows = order[loc[valid]]
    m = len(rows)
    sp, sv = cfg.pos_noise_std_m, cfg.vel_noise_std_mps
    p = np.asarray(pos, dtype=np.float64)[rows] + rng.normal(0.0, sp, (m, 2))
    v = np.asarray(vel, dtype=np.float64)[rows] + rng.normal(0.0, sv, (m, 2))
    cov = np.broadcast_to(np.eye(2) * max(sp, 1e-3) ** 2, (m, 2, 2)).copy()
    score = np.minimum(1.0, n_hits[valid] / 10.0)
    return Detections(scan.t, p, v, cov, score.astype(np.float64), agent_id[rows])
