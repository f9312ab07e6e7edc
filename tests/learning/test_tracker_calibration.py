"""q fitted on the beliefs of the tracker that feeds the method (imputation.calibrate_trackers):
the offline smoother holds people Vanilla-MOT misses, so fewer are left hidden to impute."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from socialfg.config import load_config
from socialfg.data import eligible_agents, load_scene, training_part
from socialfg.evaluation.metrics import hidden_people
from socialfg.learning import model as model_mod
from socialfg.simulation import eval_frames
from socialfg.ties import learn_tie_model

HERMES = Path(__file__).resolve().parents[2] / "data" / "raw" / "HERMES" / "Corridor-1D" / "uo-300-300-300.txt"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def dense():
    cfg = load_config(None, {"imputation.calibration_robots": 2, "imputation.calibration_frames": 6})
    scene = load_scene(HERMES, cfg=cfg.data)
    train = training_part(scene.trajectories, cfg.data)
    return cfg, scene, train, learn_tie_model(train, cfg=cfg.ties)


def test_the_smoothers_view_holds_hidden_people_that_vanillas_misses(dense):
    cfg, scene, train, ties = dense
    rid = int(eligible_agents(train, min_duration_s=cfg.evaluation.min_robot_duration_s)[3])
    frames = eval_frames(train, rid, cfg=cfg)[:8]
    from socialfg.pipeline.frame import with_belief

    seen = list(model_mod._robot_observations(train, scene, rid, frames, ties, cfg=cfg,
                                              rng=np.random.default_rng(5), trackers=("fg_offline",)))
    alone = list(model_mod._robot_observations(train, scene, rid, frames, ties, cfg=cfg,
                                               rng=np.random.default_rng(5), trackers=()))
    # one simulation feeds both views: Vanilla-MOT's is the one it would be alone
    for a, b in zip(seen, alone, strict=True):
        np.testing.assert_array_equal(a.detections.pos, b.detections.pos)
    views = {None: seen, "fg_offline": [with_belief(o, "fg_offline") for o in seen]}
    assert [o.frame for o in views[None]] == [o.frame for o in views["fg_offline"]] == frames.tolist()
    n_hidden = {k: 0 for k in views}
    for name, obs in views.items():
        for o in obs:
            n_hidden[name] += int(hidden_people(o.gt_pos, o.detections.pos, radius_m=0.5).sum())
    # the same sensing: the smoother's beliefs hold more of the crowd, so fewer people are hidden
    assert n_hidden["fg_offline"] < n_hidden[None], n_hidden
    scores = np.concatenate([o.detections.score for o in views["fg_offline"]])
    assert np.any(scores < 1.0)  # bridged / coasting people are believed too (score 0.5)


def test_learn_model_fits_one_calibration_per_tracker_and_only_those(dense):
    cfg, scene, train, _ = dense
    both = replace(cfg, imputation=replace(cfg.imputation, calibrate_trackers=("fg", "fg_offline")))
    m = model_mod.learn_model(train, scene, cfg=both, rng=np.random.default_rng(0))
    assert set(m.tracker_calibrations) == {"fg", "fg_offline"}
    for name in ("fg", "fg_offline"):
        assert m.tracker_calibrations[name] != m.calibration
        assert f"calibration for {name}" in m.provenance["learned"]

    none = replace(cfg, imputation=replace(cfg.imputation, calibrate_trackers=()))
    m0 = model_mod.learn_model(train, scene, cfg=none, rng=np.random.default_rng(0))
    assert m0.tracker_calibrations == {} and m0.calibration == m.calibration  # Vanilla's fit is untouched
    # each view draws from a stream keyed by its name: the smoother's calibration is the same with or
    # without the fg view beside it (model.VIEW_STREAMS)
    alone = replace(cfg, imputation=replace(cfg.imputation, calibrate_trackers=("fg_offline",)))
    m1 = model_mod.learn_model(train, scene, cfg=alone, rng=np.random.default_rng(0))
    assert m1.tracker_calibrations["fg_offline"] == m.tracker_calibrations["fg_offline"]


def test_a_run_learns_only_the_tracker_calibrations_its_methods_use():
    from socialfg.learning import for_methods

    cfg = load_config(None)
    assert cfg.imputation.calibrate_trackers == ("fg_offline",)
    assert for_methods(cfg, ("vanilla", "ties", "fg")).imputation.calibrate_trackers == ()
    assert for_methods(cfg, ("vanilla", "fg_offline")) is cfg
    both = replace(cfg, imputation=replace(cfg.imputation, calibrate_trackers=("fg", "fg_offline")))
    assert for_methods(both, ("vanilla", "ties", "fg")).imputation.calibrate_trackers == ("fg",)
