"""Shared fixtures."""
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo_root() -> Path:
    return REPO


@pytest.fixture
def data_root() -> Path:
    return REPO / "data" / "raw"
