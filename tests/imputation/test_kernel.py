"""The compiled Alg. 1 loop (socialfg.imputation.kernel) against the numpy loop: the same cells,
communities and errors on recorded HERMES frames, for every claim and tie-evidence mode."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from socialfg import api
from socialfg.config import load_config
from socialfg.data import evaluation_part, load_scene
from socialfg.evaluation.bench import dense_frames
from socialfg.imputation import impute
from socialfg.imputation.kernel import HAVE_NUMBA
from socialfg.pipeline import tie_lookup
from socialfg.simulation import robot_frames
from socialfg.ties import build_communities

RAW = Path(__file__).resolve().parents[2] / "data" / "raw"
pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


@pytest.fixture(scope="module")
def dense_obs():
    cfg = load_config(None, {"imputation.hypotheses": 6})
    scene = load_scene(RAW / "HERMES/Corridor-1D/uo-300-300-300.txt", cfg=cfg.data)
    test = evaluation_part(scene.trajectories, cfg.data)
    dense = dense_frames(test, min_people=30, radius_m=cfg.sensing.range_max_m, ids=np.unique(test.agent_id)[:40])
    rid, frames = max(dense.items(), key=lambda kv: len(kv[1]))
    obs = list(robot_frames(scene.trajectories, scene.obstacles, rid, cfg=cfg, rng=np.random.default_rng(1),
                            frame_filter=frames[::8][:3]))
    return cfg, api.load_model(), obs


@pytest.mark.parametrize("over", [{}, {"claim": False}, {"tie_evidence": False}, {"max_virtual": 3},
                                  {"draw_min_q": 0.3}])
def test_kernel_draws_what_the_numpy_loop_draws(dense_obs, over):
    cfg, model, obs = dense_obs
    lookup = tie_lookup(model.ties, cfg)
    total = 0
    for o in obs:
        det = o.detections
        comm = build_communities(det.pos, det.vel, o.strong, o.blind.grid, cfg=cfg.communities)
        out = {}
        for fast in (True, False):
            icfg = dataclasses.replace(cfg.imputation, fast_kernel=fast, gate=False, **over)
            out[fast] = impute(det, comm, o.blind, lookup, model.calibration, robot_pos=o.robot_pos, cfg=icfg,
                               rng=np.random.default_rng(7))
        np.testing.assert_array_equal(out[True][0].q, out[False][0].q)
        for a, b in zip(out[True][1], out[False][1]):
            np.testing.assert_array_equal(a.pos, b.pos)
            np.testing.assert_array_equal(a.community, b.community)
            np.testing.assert_array_equal(a.vel, b.vel)
            assert a.error == pytest.approx(b.error, rel=1e-12, abs=1e-12)
            total += len(a)
    assert total > (5 if over.get("max_virtual") else 20)  # the frames do impute people


def test_a_draw_floor_places_every_agent_where_q_was_above_it(dense_obs):
    """imputation.draw_min_q: each agent sits on a cell whose q, when it was placed, exceeded the
    floor (the local-maximum move only climbs), so the error -sum log q is below n log(1/floor)."""
    cfg, model, obs = dense_obs
    lookup = tie_lookup(model.ties, cfg)
    floor = 0.75  # above the mean q of the agents drawn without it on these dense frames
    placed, unfloored = 0, 0.0
    for o in obs:
        det = o.detections
        comm = build_communities(det.pos, det.vel, o.strong, o.blind.grid, cfg=cfg.communities)
        for d_min in (0.0, floor):
            icfg = dataclasses.replace(cfg.imputation, gate=False, draw_min_q=d_min)
            _, hyps = impute(det, comm, o.blind, lookup, model.calibration, robot_pos=o.robot_pos, cfg=icfg,
                             rng=np.random.default_rng(3))
            worst = max((h.error / len(h) for h in hyps if len(h)), default=0.0)
            if d_min:
                placed += sum(len(h) for h in hyps)
                assert worst < np.log(1.0 / floor)
            else:
                unfloored = max(unfloored, worst)
    assert placed > 0
    assert unfloored > np.log(1.0 / floor)  # without the floor agents did land below it


def test_a_models_own_draw_floor_overrides_the_configured_one(dense_obs):
    """Calibration.draw_min_q (fitted with the gate, imputation.fit_draw_min_q) is the floor Alg. 1
    uses; None leaves the config's: a model floored at 0.75 under a config of 0 draws exactly what the
    config 0.75 draws, and differs from the config's 0."""
    cfg, model, obs = dense_obs
    lookup = tie_lookup(model.ties, cfg)
    o = obs[0]
    det = o.detections
    comm = build_communities(det.pos, det.vel, o.strong, o.blind.grid, cfg=cfg.communities)

    def draw(calib, d_min):
        icfg = dataclasses.replace(cfg.imputation, gate=False, draw_min_q=d_min)
        _, hyps = impute(det, comm, o.blind, lookup, calib, robot_pos=o.robot_pos, cfg=icfg,
                         rng=np.random.default_rng(5))
        return np.concatenate([h.pos for h in hyps])

    own = dataclasses.replace(model.calibration, draw_min_q=0.75)
    floored = draw(own, 0.0)
    np.testing.assert_array_equal(floored, draw(dataclasses.replace(model.calibration, draw_min_q=None), 0.75))
    unfloored = draw(dataclasses.replace(model.calibration, draw_min_q=None), 0.0)
    assert len(floored) > 0 and not (floored.shape == unfloored.shape and np.array_equal(floored, unfloored))
