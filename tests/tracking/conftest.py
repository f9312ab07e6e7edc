"""Tiny scenes for the tracker: people on straight lines seen at 10 Hz, and visibility grids."""
from __future__ import annotations

import numpy as np
import pytest

from socialfg.types import BlindSpotGrid, Detections, GridSpec

FPS = 10.0


def detections(t: float, pos) -> Detections:
    """Detections at ``pos`` (M, 2) m with no velocity and a unit score."""
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    m = len(pos)
    return Detections(t, pos, np.zeros((m, 2)), np.broadcast_to(np.eye(2) * 0.05**2, (m, 2, 2)),
                      np.ones(m), np.full(m, -1, dtype=np.int64))


def straight_walk(start, vel, t) -> np.ndarray:
    """(T, 2) positions of a person walking from ``start`` at constant ``vel`` (m/s) at times ``t``."""
    return np.asarray(start, float)[None, :] + np.asarray(t, float)[:, None] * np.asarray(vel, float)[None, :]


def blind_grid(*, seen_free: bool, center=(0.0, 0.0), half_m: float = 8.0) -> BlindSpotGrid:
    """A visibility grid around ``center`` where every cell is seen-free (or none is)."""
    grid = GridSpec.around(np.asarray(center, float), half_size_m=half_m, cells_per_m=8.0)
    free = np.full(grid.shape, seen_free, dtype=bool)
    return BlindSpotGrid(grid, np.where(free, 0.0, 1.0), free)


def crossing(angle_deg: float, *, seed: int, noise_m: float = 0.03, speed_mps: float = 1.2):
    """Two people on straight paths crossing at ``angle_deg``, both at the origin at t = 4 s.

    10 Hz for 8 s; detections are the true positions plus Gaussian noise (seeded).

    Returns:
        ``t (T,)`` s, ``truth (T, 2, 2)`` m and ``noisy (T, 2, 2)`` m, indexed [time, person, xy].
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0, 8.0 + 1e-9, 1 / FPS)
    b = np.deg2rad(angle_deg)
    va = speed_mps * np.array([1.0, 0.0])
    vb = speed_mps * np.array([np.cos(b), np.sin(b)])
    truth = np.stack([straight_walk(-4 * va, va, t), straight_walk(-4 * vb, vb, t)], axis=1)
    return t, truth, truth + rng.normal(0.0, noise_m, truth.shape)


@pytest.fixture
def crossing_scene():
    """:func:`crossing` as a fixture."""
    return crossing


@pytest.fixture
def make_detections():
    """:func:`detections` as a fixture."""
    return detections


@pytest.fixture
def make_blind():
    """:func:`blind_grid` as a fixture."""
    return blind_grid


@pytest.fixture
def walk():
    """:func:`straight_walk` as a fixture."""
    return straight_walk
