"""Tie histograms: binning, normalisation, mean-1 maps."""
from pathlib import Path

import numpy as np
import pytest

from socialfg.config import TiesConfig
from socialfg.data.eth import load_eth
from socialfg.errors import InputError, ShapeError
from socialfg.ties import learn_tie_model, mean_one, polar_edges, tie_model_from_samples
from socialfg.types import Trajectories

CFG = TiesConfig()


def random_ties(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    delta = rng.normal(0.0, 1.5, (n, 2)) + [1.0, 0.0]
    return delta, rng.random(n) < 0.3


def test_paper_bins():
    r, t = polar_edges(cfg=CFG)
    assert len(r) == 21 and len(t) == 37
    assert r[-1] == pytest.approx(5.0) and t[0] == pytest.approx(-np.pi) and t[-1] == pytest.approx(np.pi)


@pytest.mark.parametrize("smoothing", [0.0, 1.0, 2.5], ids=["raw", "smooth1", "smooth2.5"])
def test_densities_integrate_to_one(smoothing):
    delta, strong = random_ties()
    model = tie_model_from_samples(delta, strong, cfg=TiesConfig(smoothing_bins=smoothing))
    areas = model.bin_areas()
    assert model.strong.shape == (20, 36)
    for kind in ("strong", "absent"):
        dens = getattr(model, kind)
        assert (dens >= 0).all()
        assert np.sum(dens * areas) == pytest.approx(1.0, abs=1e-12)
        assert np.sum(mean_one(model, kind) * areas) / np.sum(areas) == pytest.approx(1.0, abs=1e-12)
    assert model.n_strong == strong.sum() and model.n_absent == (~strong).sum()
    assert model.padding == CFG.padding


def test_single_sample_lands_in_its_bin():
    model = tie_model_from_samples(np.array([[1.1, 0.01]]), np.array([True]), cfg=TiesConfig(smoothing_bins=0))
    ir, it = np.unravel_index(np.argmax(model.strong), model.strong.shape)
    assert (ir, it) == (4, 18)  # r in [1.0, 1.25), theta in [0, 10 deg)
    assert model.strong[ir, it] == pytest.approx(1.0 / model.bin_areas()[ir, it])
    assert np.count_nonzero(model.strong) == 1


def test_empty_class_is_uniform_disk():
    delta, _ = random_ties(100)
    model = tie_model_from_samples(delta, np.zeros(100, dtype=bool), cfg=CFG)
    np.testing.assert_allclose(model.strong, 1.0 / (np.pi * 25.0))
    np.testing.assert_allclose(mean_one(model, "strong"), 1.0)
    assert model.n_strong == 0
    empty = tie_model_from_samples(np.zeros((0, 2)), np.zeros(0, dtype=bool), cfg=CFG)
    np.testing.assert_allclose(empty.absent, 1.0 / (np.pi * 25.0))


def test_samples_beyond_r_max_are_dropped():
    model = tie_model_from_samples(np.array([[0.5, 0.0], [7.0, 0.0]]), np.array([True, True]),
                                   cfg=TiesConfig(smoothing_bins=0))
    assert model.strong[2, 18] * model.bin_areas()[2, 18] == pytest.approx(1.0)


def test_errors():
    model = tie_model_from_samples(*random_ties(50), cfg=CFG)
    with pytest.raises(InputError):
        mean_one(model, "weak")
    with pytest.raises(ShapeError):
        tie_model_from_samples(np.zeros((3, 2)), np.zeros(2, dtype=bool), cfg=CFG)
    with pytest.raises(ShapeError):
        tie_model_from_samples(np.full((1, 2), np.nan), np.ones(1, dtype=bool), cfg=CFG)


def test_a_direction_free_sample_is_spread_over_its_ring():
    """A sample whose first agent has no heading counts 1/Bt in every angular bin at its distance."""
    model = tie_model_from_samples(np.array([[1.1, 0.0]]), np.array([True]), cfg=TiesConfig(smoothing_bins=0),
                                   directed=np.array([False]))
    ring = model.strong[4]  # r in [1.0, 1.25)
    np.testing.assert_allclose(ring, ring[0], rtol=1e-12)
    assert ring[0] > 0 and np.all(np.delete(model.strong, 4, axis=0) == 0)
    assert np.sum(model.strong * model.bin_areas()) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ShapeError):
        tie_model_from_samples(np.zeros((2, 2)), np.zeros(2, bool), cfg=CFG, directed=np.zeros(3, bool))


def test_histograms_learned_on_a_turned_recording_are_the_same():
    """ETH hotel (people standing at the tram stop: 305 of its 5,210 ties at stride 5 start from
    someone who never moves) turned by 0.7 rad and shifted: the same histograms, bin for bin.
    With heading 0 for who never moves they differed."""
    tr = load_eth(Path(__file__).resolve().parents[2] / "data/raw/ETH/seq_hotel/obsmat.txt")
    rot = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    turned = Trajectories(tr.frame, tr.t, tr.agent_id, tr.pos @ rot.T + [3.0, -2.0], tr.vel @ rot.T, tr.fps,
                          tr.source)
    m0, m1 = (learn_tie_model(t, cfg=CFG, frame_stride=5) for t in (tr, turned))
    assert (m0.n_strong, m0.n_absent) == (m1.n_strong, m1.n_absent) == (1314, 3896)
    np.testing.assert_allclose(m1.strong, m0.strong, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m1.absent, m0.absent, rtol=0, atol=1e-12)
