"""Loaders against the bundled real files (counts from data/raw/SOURCES.md)."""
from pathlib import Path

import numpy as np
import pytest

from socialfg.data import (corridor_width_m, detect_format, finite_difference_velocity, hermes_walls, load_eth,
                           load_hermes, load_map_xml, load_scene, load_sdd, load_ucy)
from socialfg.config import DataConfig
from socialfg.types import Trajectories

RAW = Path(__file__).resolve().parents[2] / "data/raw"


def _check_table(tr: Trajectories) -> None:
    assert len(tr) > 0
    assert np.all(np.isfinite(tr.pos)) and np.all(np.isfinite(tr.vel))
    np.testing.assert_allclose(tr.t, tr.frame / tr.fps)
    key = tr.frame * (tr.agent_id.max() + 1) + tr.agent_id
    assert np.all(np.diff(key) > 0)


def _median_speed(tr: Trajectories) -> float:
    return float(np.median(np.linalg.norm(tr.vel, axis=1)))


@pytest.mark.parametrize("seq, peds, rows, f0, f1, fps", [
    ("seq_eth", 360, 8908, 780, 12381, 15.0),
    ("seq_hotel", 390, 6544, 1, 18061, 25.0),
], ids=["eth", "hotel"])
def test_eth_counts(seq, peds, rows, f0, f1, fps):
    tr = load_eth(RAW / "ETH" / seq / "obsmat.txt")
    _check_table(tr)
    assert len(tr) == rows and len(tr.agents) == peds
    assert (tr.frame.min(), tr.frame.max()) == (f0, f1)
    assert tr.fps == fps
    assert 0.3 < _median_speed(tr) < 2.0


def test_eth_velocities_match_finite_differences():
    tr = load_eth(RAW / "ETH/seq_eth/obsmat.txt")
    fd = finite_difference_velocity(tr.frame, tr.t, tr.agent_id, tr.pos)
    moving = np.bincount(tr.agent_id)[tr.agent_id] >= 3
    err = np.linalg.norm(fd[moving] - tr.vel[moving], axis=1)
    assert np.median(err) < 0.15  # m/s; the authors' velocities are smoothed differences
    cos = np.sum(fd[moving] * tr.vel[moving], axis=1) / (
        np.linalg.norm(fd[moving], axis=1) * np.linalg.norm(tr.vel[moving], axis=1) + 1e-9)
    assert np.median(cos) > 0.98


@pytest.mark.parametrize("seq, agents", [("zara01", 148), ("zara02", 204)])
def test_ucy(seq, agents):
    tr = load_ucy(RAW / "UCY" / seq / "annotation.vsp")
    _check_table(tr)
    assert len(tr.agents) == agents
    assert tr.fps == 25.0
    assert np.all(tr.frame % 10 == 0)
    # 2.5 Hz inside each track
    o = np.lexsort((tr.frame, tr.agent_id))
    same = tr.agent_id[o][1:] == tr.agent_id[o][:-1]
    np.testing.assert_allclose(np.diff(tr.t[o])[same], 0.4)
    assert 0.3 < _median_speed(tr) < 2.0
    # metres: the zara scene is about 15 m x 12 m
    assert np.ptp(tr.pos[:, 0]) < 25 and np.ptp(tr.pos[:, 1]) < 20


def test_ucy_interpolation_grid():
    """First spline of zara01: control frames 0..265 -> samples 10, 20, ..., 260."""
    tr = load_ucy(RAW / "UCY/zara01/annotation.vsp")
    f = tr.frame[tr.agent_id == 0]
    np.testing.assert_array_equal(f, np.arange(10, 265, 10))


HERMES = [
    ("Corridor-1D/uo-050-180-180.txt", 61, 43, 1017),
    ("Corridor-1D/uo-180-180-180.txt", 220, 29, 1467),
    ("Corridor-1D/uo-300-300-300.txt", 349, 115, 1439),
    ("Corridor-2D/bo-360-050-050.txt", 118, 84, 1056),
    ("Corridor-2D/bo-360-075-075.txt", 136, 33, 1181),
    ("Corridor-2D/bo-360-090-090.txt", 214, 102, 1160),
]


@pytest.mark.parametrize("name, peds, f0, f1", HERMES, ids=[h[0].split("/")[1][:-4] for h in HERMES])
def test_hermes_counts_and_units(name, peds, f0, f1):
    path = RAW / "HERMES" / name
    tr = load_hermes(path)
    _check_table(tr)
    assert len(tr.agents) == peds
    assert (tr.frame.min(), tr.frame.max()) == (f0, f1)
    assert tr.fps == 16.0
    assert 0.3 < _median_speed(tr) < 2.0
    b = corridor_width_m(path)
    # after the axis swap the corridor runs along x and its width is along y
    assert np.ptp(tr.pos[:, 0]) > 12.0
    inside = (tr.pos[:, 1] >= -0.2) & (tr.pos[:, 1] <= b + 0.2)
    assert inside.mean() >= (0.95 if name.startswith("Corridor-1D") else 0.85)
    walls = hermes_walls(path, tr)
    seg = walls.segments
    assert seg.shape == (2, 2, 2)
    np.testing.assert_allclose(seg[:, :, 1], [[0, 0], [b, b]])
    in_span = (tr.pos[:, 0] >= seg[0, 0, 0]) & (tr.pos[:, 0] <= seg[0, 1, 0])
    assert np.mean(in_span & ~inside) < 0.005  # almost nobody walks inside a wall
    assert np.mean(in_span) > 0.5


def test_hermes_uo_180_corridor_width():
    tr = load_hermes(RAW / "HERMES/Corridor-1D/uo-180-180-180.txt")
    y = tr.pos[:, 1]
    assert np.mean((y >= -0.2) & (y <= 2.0)) >= 0.95
    assert corridor_width_m("uo-050-180-180.txt") == 1.8
    assert corridor_width_m("bo-360-075-075.txt") == 3.6


def test_hermes_bo_walls_match_paper_config():
    """The paper's config for bo-360-075-075: walls y = 0 and 3.6 for x in [-4.5, 4.5]."""
    path = RAW / "HERMES/Corridor-2D/bo-360-075-075.txt"
    seg = hermes_walls(path, load_hermes(path)).segments
    np.testing.assert_allclose(seg[0, :, 0], [-4.5, 4.5], atol=0.5)


def test_sdd_hyang_video7():
    path = RAW / "SDD/hyang/video7/annotations.txt"
    tr = load_sdd(path)
    _check_table(tr)
    assert len(tr.agents) == 28  # pedestrians only
    assert tr.fps == 30.0
    assert np.all(tr.frame % 6 == 0)
    n_frames = len(tr.frames)
    assert 20 < len(tr) / n_frames < 25  # SOURCES.md: about 22.6 non-lost pedestrians per frame
    assert 0.3 < _median_speed(tr) < 2.0
    everyone = load_sdd(path, labels=None, sampling_rate=1)
    assert len(everyone.agents) == 36 and everyone.frame.max() <= 573
    # scale 0.03540125 m/px: the scene is some tens of metres
    assert 10 < np.ptp(tr.pos[:, 0]) < 100


def test_map_xml():
    obs = load_map_xml(RAW / "ETH/seq_eth/map.xml")
    assert obs.segments.shape == (4, 2, 2)
    np.testing.assert_allclose(obs.segments[0], [[-0.793, -0.595], [14.167, -0.727]])
    assert load_map_xml(RAW / "UCY/zara01/map.xml").segments.shape == (7, 2, 2)


BUNDLED = [
    ("ETH/seq_eth/obsmat.txt", "eth"), ("ETH/seq_hotel/obsmat.txt", "eth"),
    ("UCY/zara01/annotation.vsp", "ucy"), ("UCY/zara02/annotation.vsp", "ucy"),
    ("UCY/zara01/obsmat.txt", "eth"), ("UCY/zara02/obsmat.txt", "eth"),
    ("SDD/hyang/video7/annotations.txt", "sdd"), ("SDD/hyang/video7", "sdd"),
    ("ETH/seq_eth", "eth"), ("UCY/zara01", "ucy"),
] + [(f"HERMES/{h[0]}", "hermes") for h in HERMES]


@pytest.mark.parametrize("rel, fmt", BUNDLED, ids=[b[0] for b in BUNDLED])
def test_detect_format(rel, fmt):
    assert detect_format(RAW / rel) == fmt


@pytest.mark.parametrize("rel, name, fmt, n_segments", [
    ("ETH/seq_eth", "ETH/seq_eth", "eth", 4),
    ("ETH/seq_hotel/obsmat.txt", "ETH/seq_hotel", "eth", 4),
    ("UCY/zara01", "UCY/zara01", "ucy", 7),
    ("HERMES/Corridor-1D/uo-180-180-180.txt", "HERMES/uo-180-180-180", "hermes", 2),
    ("SDD/hyang/video7", "SDD/hyang/video7", "sdd", 0),
], ids=["eth", "hotel", "zara01", "hermes", "sdd"])
def test_load_scene(rel, name, fmt, n_segments):
    scene = load_scene(RAW / rel)
    assert scene.name == name and scene.format == fmt
    assert len(scene.obstacles.segments) == n_segments
    _check_table(scene.trajectories)


def test_load_scene_resamples():
    scene = load_scene(RAW / "ETH/seq_eth", cfg=DataConfig(resample_hz=5.0))
    tr = scene.trajectories
    assert tr.fps == 5.0
    assert len(tr.agents) == 360
    o = np.lexsort((tr.frame, tr.agent_id))
    same = tr.agent_id[o][1:] == tr.agent_id[o][:-1]
    np.testing.assert_allclose(np.diff(tr.t[o])[same], 0.2)
