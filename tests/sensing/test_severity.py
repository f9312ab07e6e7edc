"""Tests for socialfg.sensing.severity, with one real-data check (HERMES, slow)."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from socialfg.config import SensingConfig
from socialfg.errors import InputError
from socialfg.geometry import heading_from_velocity
from socialfg.sensing import (OCCLUSION_CLASSES, body_circles, occlusion_classes, person_visibility,
                              robot_path, scene_occlusion, simulate_scan)
from socialfg.types import Obstacles, Trajectories

CFG = SensingConfig()
HERMES = Path(__file__).resolve().parents[2] / "data/raw/HERMES/Corridor-1D/uo-180-180-180.txt"


def test_classes_on_boundaries():
    x = np.array([0.0, 0.1, 0.15, 0.3, 0.5, 0.7, 0.85, 1.0])
    out = occlusion_classes(x)
    assert list(out) == ["fully_visible", "partially_occluded", "largely_occluded", "fully_occluded"]
    assert list(out) == list(OCCLUSION_CLASSES)
    assert out == {k: 0.25 for k in out}


def test_classes_sum_to_one_and_empty():
    out = occlusion_classes(np.random.default_rng(0).uniform(0, 1, 101))
    assert sum(out.values()) == pytest.approx(1.0)
    assert occlusion_classes(np.zeros(0)) == {k: 0.0 for k in OCCLUSION_CLASSES}


@pytest.mark.parametrize("bad", [[0.5, np.nan], [-0.1], [1.2]], ids=["nan", "negative", "above-one"])
def test_classes_reject_bad_values(bad):
    with pytest.raises(InputError):
        occlusion_classes(np.array(bad))


def test_scene_occlusion_single_file():
    # Three people walking in single file along +x; robot replaces the first.
    n, fps = 5, 10.0
    frame = np.repeat(np.arange(n), 3)
    ids = np.tile([1, 2, 3], n)
    x0 = np.tile([0.0, 2.0, 4.0], n) + 0.1 * frame
    pos = np.column_stack([x0, np.zeros(3 * n)])
    vel = np.tile([1.0, 0.0], (3 * n, 1))
    traj = Trajectories(frame, frame / fps, ids, pos, vel, fps, "single file")
    cfg = replace(CFG, body_model="body")
    occ = scene_occlusion(traj, Obstacles(), [1], cfg=cfg)
    np.testing.assert_array_equal(occ, np.tile([0.0, 1.0], n))
    assert len(scene_occlusion(traj, Obstacles(), [1], cfg=cfg, frame_stride=2)) == 6
    with pytest.raises(InputError):
        scene_occlusion(traj, Obstacles(), [42], cfg=cfg)


def _load_hermes_inline(path: Path) -> Trajectories:
    """Columns ``ID FRAME X Y Z`` in cm at 16 fps; world x <- Y / 100, y <- X / 100."""
    raw = np.loadtxt(path)
    aid, frame = raw[:, 0].astype(np.int64), raw[:, 1].astype(np.int64)
    pos = np.column_stack([raw[:, 3], raw[:, 2]]) / 100.0
    order = np.lexsort((aid, frame))
    aid, frame, pos = aid[order], frame[order], pos[order]
    t = frame / 16.0
    vel = np.zeros_like(pos)
    for a in np.unique(aid):
        m = aid == a
        if m.sum() > 1:
            vel[m] = np.gradient(pos[m], t[m], axis=0)
    return Trajectories(frame, t, aid, pos, vel, 16.0, str(path))


@pytest.mark.slow
@pytest.mark.skipif(not HERMES.exists(), reason="HERMES data not present")
def test_hermes_corridor_occlusion_is_severe():
    traj = _load_hermes_inline(HERMES)
    mid = traj.frames[len(traj.frames) // 2]
    rows = traj.frame_slice(int(mid))
    centre = np.median(traj.pos[rows], axis=0)
    robot = int(traj.agent_id[rows][np.argmin(np.linalg.norm(traj.pos[rows] - centre, axis=1))])
    path = robot_path(traj, robot, cfg=CFG)
    k = int(np.flatnonzero(path.frame == mid)[0])

    others = np.arange(rows.start, rows.stop)
    others = others[traj.agent_id[others] != robot]
    heading = heading_from_velocity(traj.vel, traj.agent_id, still_speed_mps=CFG.still_speed_mps, no_heading=0.0)
    ids = traj.agent_id[others]
    circles, owner = body_circles(traj.pos[others], traj.vel[others], heading[others], ids,
                                  float(path.t[k]), cfg=CFG)
    pose = np.array([*path.pos[k], path.heading[k]])
    scan = simulate_scan(pose, circles, owner, Obstacles(), t=float(path.t[k]), cfg=CFG)
    frac, _, n_sub = person_visibility(scan, circles, owner, ids, cfg=CFG)
    near = np.linalg.norm(traj.pos[others] - pose[:2], axis=1) <= CFG.range_max_m
    assert near.sum() >= 20
    in_range = frac[near & (n_sub > 0)]
    assert np.mean(in_range < 0.5) > 0.5
    assert np.sum(frac[near] > 0.5) < 0.5 * near.sum()

    occ = scene_occlusion(traj, Obstacles(), [robot], cfg=CFG, frame_stride=16)
    shares = occlusion_classes(occ)
    assert shares["largely_occluded"] + shares["fully_occluded"] > 0.5
