"""Shared fixtures."""
from pathlib import Path

import pytest


@pytest.fixture
def repo_root() -> Path:
    """The repository root (``tests/..``)."""
    return Path(__file__).resolve().parents[1]
