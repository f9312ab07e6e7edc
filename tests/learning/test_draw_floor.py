"""imputation.fit_draw_min_q: each model chooses Alg. 1's draw floor (the configured one or the
paper's 0) with its gate, on the same validation frames and the same draws (docs/choices.md)."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from socialfg.config import load_config
from socialfg.data import load_scene, training_part, validation_part
from socialfg.learning import model as model_mod

HERMES = Path(__file__).resolve().parents[2] / "data" / "raw" / "HERMES" / "Corridor-1D" / "uo-300-300-300.txt"


@pytest.fixture(scope="module")
def gate_inputs():
    """The (frames, model, lookup, walks) learn_model hands to fit_training_gate on a dense run."""
    cfg = load_config(None, {"imputation.calibration_robots": 2, "imputation.calibration_frames": 4,
                             "imputation.calibrate_trackers": []})
    scene = load_scene(HERMES, cfg=cfg.data)
    seen = {}
    real = model_mod.fit_training_gate

    def spy(frames, model, lookup, **kw):
        seen.update(frames=frames, model=model, lookup=lookup, walks=kw.get("walks"))
        return real(frames, model, lookup, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(model_mod, "fit_training_gate", spy)
    try:
        traj = scene.trajectories
        model_mod.learn_model(training_part(traj, cfg.data), scene, cfg=cfg, rng=np.random.default_rng(0),
                              validation=validation_part(traj, cfg.data))
    finally:
        mp.undo()
    return cfg, seen


def _fit(cfg, seen, monkeypatch, *, threshold: float, **imputation):
    """fit_training_gate with fit_gate replaced by a fixed threshold; the summed gain of each fit."""
    totals = []

    def fixed_gate(density, gain, groups, **kw):
        totals.append(float(np.sum(gain)))
        return threshold

    monkeypatch.setattr(model_mod, "fit_gate", fixed_gate)
    c = replace(cfg, imputation=replace(cfg.imputation, **imputation))
    out = model_mod.fit_training_gate(seen["frames"], seen["model"], seen["lookup"], cfg=c,
                                      rng=np.random.default_rng(4), walks=seen["walks"])
    return out, totals


def test_the_floor_whose_gate_gains_most_is_chosen_on_the_same_draws(gate_inputs, monkeypatch):
    cfg, seen = gate_inputs
    assert len(seen["frames"]) >= 4
    chosen, (t_cfg, t_zero) = _fit(cfg, seen, monkeypatch, threshold=0.0, fit_draw_min_q=True, draw_min_q=0.5)
    assert t_cfg != t_zero  # the floor changes what is drawn on these dense frames
    assert chosen.draw_min_q == (0.5 if t_cfg >= t_zero else 0.0) and chosen.gate_min_density == 0.0
    # each candidate's gain is the one a fixed-floor fit computes: the same draws for both
    fixed_zero, (t0,) = _fit(cfg, seen, monkeypatch, threshold=0.0, fit_draw_min_q=False, draw_min_q=0.0)
    fixed_cfg, (t5,) = _fit(cfg, seen, monkeypatch, threshold=0.0, fit_draw_min_q=False, draw_min_q=0.5)
    assert (t0, t5) == (t_zero, t_cfg)
    assert fixed_zero.draw_min_q is None and fixed_cfg.draw_min_q is None  # the config's floor, as before


def test_a_closed_gate_carries_no_floor(gate_inputs, monkeypatch):
    cfg, seen = gate_inputs
    closed, totals = _fit(cfg, seen, monkeypatch, threshold=math.inf, fit_draw_min_q=True)
    assert len(totals) == 2 and closed.gate_min_density == math.inf and closed.draw_min_q is None
