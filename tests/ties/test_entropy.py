"""Normalised entropy of polar histograms, paper §Analysis of Tie Patterns."""
import numpy as np
import pytest

from socialfg.config import TiesConfig
from socialfg.errors import InputError, ShapeError
from socialfg.ties import normalized_entropy, polar_edges, tie_entropies, tie_model_from_samples


def areas():
    r, t = polar_edges(cfg=TiesConfig())
    return 0.5 * np.diff(r**2)[:, None] * np.diff(t)[None, :]


def test_uniform_disk_is_one():
    a = areas()
    assert normalized_entropy(np.full(a.shape, 1.0 / (np.pi * 25.0)), a) == pytest.approx(1.0, abs=1e-9)
    # Unnormalised input is renormalised.
    assert normalized_entropy(np.full(a.shape, 3.0), a) == pytest.approx(1.0, abs=1e-9)


def test_concentrated_is_much_lower():
    a = areas()
    d = np.zeros(a.shape)
    d[8, 18] = 1.0 / a[8, 18]
    h = normalized_entropy(d, a)
    assert h == pytest.approx(np.log(a[8, 18]) / np.log(np.pi * 25.0))
    assert h < 0.0  # a bin smaller than 1 m^2: negative differential entropy
    half = np.where(np.arange(36) < 18, 1.0, 0.0)[None, :] * np.ones((20, 1))
    assert normalized_entropy(half, a) == pytest.approx(np.log(np.pi * 25.0 / 2) / np.log(np.pi * 25.0))


def test_errors():
    a = areas()
    with pytest.raises(ShapeError):
        normalized_entropy(np.ones((2, 2)), a)
    with pytest.raises(ShapeError):
        normalized_entropy(-np.ones(a.shape), a)
    with pytest.raises(InputError):
        normalized_entropy(np.zeros(a.shape), a)
    with pytest.raises(InputError):
        normalized_entropy(np.ones((1, 4)), np.full((1, 4), 0.1))  # disk of 0.4 m^2


def test_tie_entropies():
    rng = np.random.default_rng(0)
    delta = np.concatenate([rng.normal([0.8, 0.0], 0.1, (500, 2)), rng.uniform(-3, 3, (500, 2))])
    strong = np.r_[np.ones(500, bool), np.zeros(500, bool)]
    h = tie_entropies(tie_model_from_samples(delta, strong, cfg=TiesConfig()))
    assert set(h) == {"strong", "absent"} and h["strong"] < h["absent"] <= 1.0
    assert isinstance(h["strong"], float)
