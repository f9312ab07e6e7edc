"""Tie patterns on a real HERMES uni-directional corridor, paper §Analysis of Tie Patterns."""
from pathlib import Path

import numpy as np
import pytest

from socialfg.config import TiesConfig
from socialfg.ties import learn_tie_model, mean_one, tie_entropies
from socialfg.types import Trajectories

HERMES_UO = Path(__file__).resolve().parents[2] / "data/raw/HERMES/Corridor-1D/uo-180-180-180.txt"


def _inline_hermes(path: Path) -> Trajectories:
    """``ID FRAME X Y Z`` in cm at 16 fps; x <- Y / 100, y <- X / 100; np.gradient velocities."""
    raw = np.loadtxt(path)
    aid, frame = raw[:, 0].astype(np.int64), raw[:, 1].astype(np.int64)
    pos = np.stack([raw[:, 3], raw[:, 2]], axis=1) / 100.0
    order = np.lexsort((frame, aid))
    vel = np.zeros_like(pos)
    for a in np.unique(aid):
        rows = order[aid[order] == a]
        if len(rows) > 1:
            vel[rows] = np.gradient(pos[rows], frame[rows] / 16.0, axis=0)
    by_frame = np.lexsort((aid, frame))
    return Trajectories(frame[by_frame], frame[by_frame] / 16.0, aid[by_frame], pos[by_frame],
                        vel[by_frame], 16.0, f"hermes:{path}")


def _load(path: Path) -> Trajectories:
    try:
        from socialfg.data import load_hermes
    except ImportError:
        try:
            from socialfg.data.hermes import load_hermes
        except ImportError:
            return _inline_hermes(path)
    return load_hermes(path)


@pytest.mark.slow
@pytest.mark.skipif(not HERMES_UO.exists(), reason="HERMES data not present")
def test_hermes_unidirectional_strong_ties_are_more_structured():
    model = learn_tie_model(_load(HERMES_UO), cfg=TiesConfig())
    assert model.n_strong > 1000 and model.n_absent > 1000
    areas = model.bin_areas()
    for kind in ("strong", "absent"):
        dens = getattr(model, kind)
        assert np.all(np.isfinite(dens)) and np.all(dens >= 0)
        assert np.sum(dens * areas) == pytest.approx(1.0, abs=1e-9)
        assert np.sum(mean_one(model, kind) * areas) / areas.sum() == pytest.approx(1.0, abs=1e-9)
    h = tie_entropies(model)
    assert 0.0 < h["strong"] < h["absent"] <= 1.0  # lines of people: strong ties are structured
    # People in a line follow each other: strong ties lie mostly ahead of or behind i.
    theta = 0.5 * (model.theta_edges[:-1] + model.theta_edges[1:])
    mass = (model.strong * areas).sum(axis=0)
    assert mass[np.abs(np.cos(theta)) > np.cos(np.radians(45))].sum() > 0.5
