"""Fixtures of the property tests: the shipped social model and its tie rasters, loaded once."""
from __future__ import annotations

from functools import lru_cache

import pytest

from socialfg.config import Config


@lru_cache(maxsize=1)
def shipped_model():
    """(model, tie lookup) of ``socialfg/models/default.npz`` at the default grid resolution."""
    from socialfg.api import load_model
    from socialfg.pipeline.frame import tie_lookup

    model = load_model()
    return model, tie_lookup(model.ties, Config())


@pytest.fixture(scope="module")
def social():
    """The shipped :class:`~socialfg.types.SocialModel` and its :class:`~socialfg.ties.lookup.TieLookup`."""
    return shipped_model()
