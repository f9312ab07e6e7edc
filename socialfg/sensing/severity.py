"""Occlusion severity in a crowd (paper §Occlusion Severity in Crowd, Fig. fig:occlusion-severity).

"This is done by repeating the simulation, each time replacing one pedestrian with the robot. Then
we estimate the percentage of sensing rays that are occluded for each pedestrian."
"""
from __future__ import annotations

import logging
from types import MappingProxyType
from typing import Final, Mapping

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.errors import InputError
from socialfg.geometry import heading_from_velocity
from socialfg.sensing.lidar import body_circles, simulate_scan
from socialfg.sensing.robot import robot_path
from socialfg.sensing.visibility import person_visibility
from socialfg.types import Obstacles, Trajectories

log = logging.getLogger(__name__)

#: The paper's four classes by occluded fraction of a person's rays: ``[lo, hi)``, the last closed.
OCCLUSION_CLASSES: Final[Mapping[str, tuple[float, float]]] = MappingProxyType({
    "fully_visible": (0.0, 0.15),
    "partially_occluded": (0.15, 0.50),
    "largely_occluded": (0.50, 0.85),
    "fully_occluded": (0.85, 1.0),
})
_EDGES = np.array([hi for _, hi in OCCLUSION_CLASSES.values()][:-1])


def occlusion_classes(occluded_frac: NDArray) -> dict[str, float]:
    """Share of people in each of the paper's occlusion classes (§Occlusion Severity).

    Fully-Visible [0, 15 %), Partially-Occluded [15, 50 %), Largely-Occluded [50, 85 %),
    Fully-Occluded [85, 100 %]; a value on a boundary goes to the more occluded class.

    Args:
        occluded_frac: (n,) float64 in [0, 1], fraction of each person's subtended rays occluded.
    Returns:
        ``{class name: share}`` with the keys of :data:`OCCLUSION_CLASSES` in order; the shares
        sum to 1, or are all 0 when ``n`` is 0.
    Raises:
        InputError: a value is not finite or lies outside [0, 1].
    """
    x = np.asarray(occluded_frac, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(x)) or np.any((x < 0.0) | (x > 1.0)):
        raise InputError("occlusion_classes: occluded fractions must be finite and in [0, 1]")
    if len(x) == 0:
        return {name: 0.0 for name in OCCLUSION_CLASSES}
    counts = np.bincount(np.searchsorted(_EDGES, x, side="right"), minlength=len(OCCLUSION_CLASSES))
    return {name: float(c) / len(x) for name, c in zip(OCCLUSION_CLASSES, counts)}


def scene_occlusion(traj: Trajectories, obstacles: Obstacles, robot_ids: NDArray, *,
                    cfg: SensingConfig, frame_stride: int = 1) -> NDArray:
    """Occluded fraction of every in-range person, over robot runs (paper §Occlusion Severity).

    For each robot id the robot replays that pedestrian (:func:`robot_path`); at every
    ``frame_stride``-th frame of its path it scans the other people present at that frame (the
    crowd without the robot) and the walls, noise-free, and records ``1 - visible_frac`` of each
    person with ``n_subtended > 0`` (:func:`person_visibility`).

    Choice: people's headings (which orient their legs) come from their recorded velocity, held
    below ``cfg.still_speed_mps``; the scans are exact (no noise or dropouts) so the result is
    deterministic.

    Args:
        traj: the trajectory table.
        obstacles: the scene's walls.
        robot_ids: (Q,) int64 pedestrians to replace in turn.
        cfg: sensing config.
        frame_stride: keep every this-many-th frame of each robot path (>= 1).
    Returns:
        (n,) float64 in [0, 1], concatenated over robots and frames.
    Raises:
        InputError: a robot id is not in ``traj`` or ``frame_stride < 1``.
    """
    if frame_stride < 1:
        raise InputError(f"scene_occlusion: frame_stride must be >= 1, found {frame_stride}")
    heading = heading_from_velocity(traj.vel, traj.agent_id, still_speed_mps=cfg.still_speed_mps,
                                    no_heading=0.0)  # a body needs some orientation
    out: list[NDArray] = []
    for rid in np.asarray(robot_ids, dtype=np.int64).reshape(-1):
        path = robot_path(traj, int(rid), cfg=cfg)
        for k in range(0, len(path.t), frame_stride):
            rows = traj.frame_slice(int(path.frame[k]))
            others = np.arange(rows.start, rows.stop)
            others = others[traj.agent_id[others] != rid]
            if len(others) == 0:
                continue
            t = float(path.t[k])
            ids = traj.agent_id[others]
            circles, owner = body_circles(traj.pos[others], traj.vel[others], heading[others], ids, t,
                                          cfg=cfg)
            pose = np.array([path.pos[k, 0], path.pos[k, 1], path.heading[k]])
            scan = simulate_scan(pose, circles, owner, obstacles, t=t, cfg=cfg)
            frac, _, n_sub = person_visibility(scan, circles, owner, ids, cfg=cfg)
            out.append(1.0 - frac[n_sub > 0])
    log.debug("scene_occlusion: %d person-frames over %d robots", sum(map(len, out)), len(robot_ids))
    return np.concatenate(out) if out else np.zeros(0)
