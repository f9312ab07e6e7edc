"""The imputation gate is fitted on simulated robots of the validation part (issue 11), frames the
calibration of q never saw; without a validation part on the calibration's own training frames."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from socialfg.config import load_config
from socialfg.data import load_scene, protocol_split, training_part, validation_part
from socialfg.learning import model as model_mod

HERMES = Path(__file__).resolve().parents[2] / "data" / "raw" / "HERMES" / "Corridor-1D" / "uo-180-180-180.txt"


@pytest.fixture(scope="module")
def small():
    cfg = load_config(None, {"imputation.calibration_robots": 2, "imputation.calibration_frames": 3})
    return cfg, load_scene(HERMES, cfg=cfg.data)


def _gate_frames(monkeypatch, small, *, held_out: bool):
    cfg, scene = small
    seen = {}
    real = model_mod.fit_training_gate

    def spy(frames, model, lookup, **kw):
        seen["frames"] = [obs.frame for _, obs in frames]
        return real(frames, model, lookup, **kw)

    monkeypatch.setattr(model_mod, "fit_training_gate", spy)
    traj = scene.trajectories
    val = validation_part(traj, cfg.data) if held_out else None
    model_mod.learn_model(training_part(traj, cfg.data), scene, cfg=cfg, rng=np.random.default_rng(0), validation=val)
    return seen["frames"]


def test_gate_is_fitted_on_validation_frames_only(monkeypatch, small):
    cfg, scene = small
    train, val, test = protocol_split(scene.trajectories, cfg.data.train_fraction, cfg.data.validation_fraction)
    frames = _gate_frames(monkeypatch, small, held_out=True)
    assert frames and all(val.frame.min() <= f <= val.frame.max() for f in frames)
    assert not set(frames) & set(train.frame.tolist()) and not set(frames) & set(test.frame.tolist())


def test_without_validation_the_gate_falls_back_to_training_frames(monkeypatch, small):
    cfg, scene = small
    train = training_part(scene.trajectories, cfg.data)
    frames = _gate_frames(monkeypatch, small, held_out=False)
    assert frames and all(f <= train.frame.max() for f in frames)
