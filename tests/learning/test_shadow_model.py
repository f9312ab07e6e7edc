"""A model learned with the scan's shadow in q's calibration (``imputation.shadow_features``): the
option flows through learning (calibration, recalibration, gate) into Algorithm 1 on a real
recording, and its calibration round-trips through the model file."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from socialfg.config import load_config
from socialfg.data import load_scene, training_part, validation_part
from socialfg.imputation.occupancy import CONTEXT_FEATURES
from socialfg.imputation.shadow import SHADOW_FEATURES, near_rows
from socialfg.learning.model import learn_model
from socialfg.pipeline.frame import impute_frame, tie_lookup
from socialfg.simulation import eval_frames
from socialfg.simulation.robot import robot_frames
from socialfg.types import SocialModel

HERMES = Path(__file__).resolve().parents[2] / "data" / "raw" / "HERMES" / "Corridor-1D" / "uo-180-180-180.txt"


@pytest.mark.parametrize("mode", ["all", "near"])
def test_a_shadow_model_learns_32_weights_and_imputes(mode, tmp_path):
    cfg = load_config(None, {"imputation.calibration_robots": 2, "imputation.calibration_frames": 4,
                             "imputation.shadow_features": mode, "imputation.calibrate_trackers": [],
                             "imputation.gate": False, "imputation.hypotheses": 2})
    scene = load_scene(HERMES, cfg=cfg.data)
    traj = scene.trajectories
    model = learn_model(training_part(traj, cfg.data), scene, cfg=cfg, rng=np.random.default_rng(0),
                        validation=validation_part(traj, cfg.data))
    ctx = np.asarray(model.calibration.context)
    assert len(ctx) == len(CONTEXT_FEATURES)
    shadow = ctx[3:]
    assert np.all(np.isfinite(ctx)) and np.any(shadow != 0.0)
    if mode == "near":  # every weight outside the near depth bins is exactly 0
        off = np.setdiff1d(np.arange(len(SHADOW_FEATURES)), near_rows())
        assert np.all(shadow[off] == 0.0)
    # the summary (summary.json) and the model file carry every weight
    assert len(model.calibration.summary()["context"]) == len(CONTEXT_FEATURES)
    model.save(tmp_path / "m.npz")
    assert SocialModel.load(tmp_path / "m.npz").calibration.context == model.calibration.context
    rid = int(np.unique(traj.agent_id)[0])
    frames = eval_frames(traj, rid, cfg=cfg)[:2]
    lookup = tie_lookup(model.ties, cfg)
    for obs in robot_frames(traj, scene.obstacles, rid, cfg=cfg, rng=np.random.default_rng(1), frame_filter=frames):
        _, occ, hyps = impute_frame(obs, model, lookup, cfg=cfg, rng=np.random.default_rng(2), gate=False)
        assert np.all((occ.q >= 0) & (occ.q <= 1)) and len(hyps) == 2
