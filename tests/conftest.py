"""Shared fixtures."""
from pathlib import Path

import pytest


@pytest.fixture
def repo_root() -> Path:
    """The repository root (``tests/..``)."""
    return Path(__file__).resolve().parents[1]


@pytest.fixture
def tiny_sweep_spec():
    """A factory of small sweep specs (:func:`_tiny_sweep_spec`)."""
    return _tiny_sweep_spec


def _tiny_sweep_spec(path: Path, *, robots: int = 1, config: str = "geometric") -> Path:
    """A sweep spec of the sparse uo-050 run, 2 seeds, the geometric detector, H = 2, 2-3 frames:
    seconds per cell (tests/evaluation/test_sweep.py, tests/test_cli_faults.py)."""
    data = Path(__file__).resolve().parents[1] / "data/raw/HERMES/Corridor-1D/uo-050-180-180.txt"
    path.write_text(f"""
[sweep]
methods = ["vanilla", "ties"]
robots = {robots}
max_frames = {2 if robots == 1 else 3}
seeds = [0, 1]

[[datasets]]
path = "{data}"
name = "uo-050"

[[configs]]
name = "{config}"
set = {{ "detection.detector" = "geometric", "imputation.hypotheses" = 2 }}
""")
    return path
