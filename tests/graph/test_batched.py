"""The batched path (numpy linearisation, socialfg.graph.batched) against the reference (GTSAM
factors, CustomFactors, solve.levenberg_marquardt): factor by factor, system by system, optimum by
optimum, and on recorded HERMES frames through the tracker and the hypothesis refinement."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import gtsam
import numpy as np
import pytest

from socialfg.config import GraphConfig, load_config
from socialfg.factors import OcclusionSurface, central_difference_args, tie_residual
from socialfg.factors.tie import tie_residuals
from socialfg.graph.batched import (batched_levenberg_marquardt, batched_marginals, normal_equations,
                                    problem_marginals, solve_problem)
from socialfg.graph.build import TieSurfaces, virtual_problem
from socialfg.graph.problem import (OcclusionFactors, Point2Priors, Problem, StatePriors, TieFactors, WnoaMotions)
from socialfg.graph.solve import levenberg_marquardt
from socialfg.graph.tracker import prior_sqrt_info
from socialfg.types import BlindSpotGrid, GridSpec, TieModel

RAW = Path(__file__).resolve().parents[2] / "data" / "raw"
R_EDGES = np.arange(0.0, 5.0001, 0.25)
T_EDGES = np.linspace(-np.pi, np.pi, 37)


def _surfaces(rng) -> TieSurfaces:
    """A lumpy random tie model (both kinds), so the surfaces have real curvature."""
    area = TieModel(R_EDGES, T_EDGES, np.ones((20, 36)), np.ones((20, 36))).bin_areas()
    strong, absent = rng.gamma(0.5, size=(20, 36)), rng.gamma(2.0, size=(20, 36))
    model = TieModel(R_EDGES, T_EDGES, strong / strong.sum() / area, absent / absent.sum() / area)
    return TieSurfaces.from_model(model)


def _blind(rng) -> BlindSpotGrid:
    grid = GridSpec.around(np.zeros(2), half_size_m=4.0, cells_per_m=8.0)
    unseen = rng.random(grid.shape) < 0.3
    return BlindSpotGrid(grid, unseen.astype(float), ~unseen)


def _random_problem(rng, *, robust: str = "huber") -> Problem:
    """Every factor type on 12 variables (6 positions, 6 velocities), keys in a gtsam range."""
    n = 12
    keys = np.array([gtsam.symbol("x", i) for i in range(n)], dtype=np.int64)
    x0 = rng.normal(0.0, 1.5, size=(n, 2))
    x0[6:] = rng.normal([1.0, 0.3], 0.4, size=(6, 2))  # velocities, away from 0
    pos, vel = np.arange(6), 6 + np.arange(6)
    surf = _surfaces(rng)
    cov = np.stack([np.cov(rng.normal(size=(4, 30))) * 0.05 for _ in range(2)])
    factors = [
        Point2Priors(pos[:4], x0[:4] + rng.normal(0, 0.4, (4, 2)), 0.15, robust, 1.345),
        Point2Priors(vel, x0[6:] + rng.normal(0, 0.2, (6, 2)), 0.5),
        StatePriors(pos[:2], vel[:2], rng.normal(size=(2, 4)), prior_sqrt_info(cov)),
        WnoaMotions(pos[:3], vel[:3], pos[3:6], vel[3:6], np.array([0.0, 0.1, 0.2]), np.array([0.1, 0.25, 0.3]), 0.02),
        TieFactors(pos[:3], vel[:3], pos[3:6], surf.strong, 1.0),
        TieFactors(pos[3:5], vel[3:5], pos[:2], surf.absent, 1.5),
        OcclusionFactors(pos[4:], OcclusionSurface(_blind(rng)), 0.1),
    ]
    return Problem(keys, x0, factors)


def _gtsam_system(problem: Problem, x: np.ndarray):
    graph, _ = problem.to_gtsam()
    values = gtsam.Values()
    for k, p in zip(problem.keys.tolist(), x):
        values.insert(int(k), gtsam.Point2(*p))
    ordering = gtsam.Ordering()
    for k in problem.keys.tolist():
        ordering.push_back(int(k))
    a, b = graph.linearize(values).jacobian(ordering)
    return graph.error(values), a.T @ a, -a.T @ b


@pytest.mark.parametrize("robust", ["huber", "cauchy", "none"])
def test_error_and_normal_equations_equal_gtsam(robust):
    """Error, H = J^T J and g = J^T r of every factor type (robust detections reweighted as GTSAM
    does) equal GTSAM's, at the start and at a perturbed point with outliers beyond the Huber knee."""
    rng = np.random.default_rng(3)
    problem = _random_problem(rng, robust=robust)
    for x in (problem.x0, problem.x0 + rng.normal(0, 0.7, problem.x0.shape)):
        err_ref, h_ref, g_ref = _gtsam_system(problem, x)
        assert problem.error(x) == pytest.approx(err_ref, rel=1e-10)
        for dense in (True, False):
            h, g = normal_equations(problem, x, dense=dense)
            h = h if dense else h.toarray()
            np.testing.assert_allclose(h, h_ref, rtol=1e-9, atol=1e-9 * np.abs(h_ref).max())
            np.testing.assert_allclose(g, g_ref, rtol=1e-9, atol=1e-9 * np.abs(g_ref).max())


def test_batched_tie_residuals_equal_the_reference_and_central_differences():
    rng = np.random.default_rng(5)
    surf = _surfaces(rng).strong
    xi, vi, xj = rng.normal(0, 1.5, (40, 2)), rng.normal([1.0, 0.0], 0.5, (40, 2)), rng.normal(0, 1.5, (40, 2))
    xj[:5] = xi[:5] + 30.0  # beyond the raster: the floor's bowl only
    r, j_xi, j_vi, j_xj = tie_residuals(surf, xi, vi, xj)
    for m in range(40):
        ref = tie_residual(surf, xi[m], vi[m], xj[m])
        np.testing.assert_allclose([r[m]], ref[0], rtol=1e-12)
        for got, want, idx in ((j_xi, ref[1], 0), (j_vi, ref[2], 1), (j_xj, ref[3], 2)):
            np.testing.assert_allclose(got[m], want[0], rtol=1e-10, atol=1e-12)
            num = central_difference_args(lambda *a: tie_residual(surf, *a)[0], (xi[m], vi[m], xj[m]), idx)
            np.testing.assert_allclose(got[m], num[0], rtol=1e-5, atol=1e-6)


def test_wnoa_whitening_is_the_covariance_inverse():
    """The motion set's whitened residual norm is e^T Q^-1 e with Q from noise.wnoa_covariance."""
    from socialfg.graph.noise import wnoa_covariance

    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, 2))
    f = WnoaMotions(np.array([0]), np.array([1]), np.array([2]), np.array([3]), np.array([1.0]), np.array([1.3]), 0.05)
    e = np.concatenate([x[2] - x[0] - 0.3 * x[1], x[3] - x[1]])
    assert f.error(x) == pytest.approx(0.5 * e @ np.linalg.solve(wnoa_covariance(0.05, 0.3), e), rel=1e-12)


def test_lm_and_marginals_equal_the_reference():
    rng = np.random.default_rng(11)
    problem = _random_problem(rng)
    cfg = GraphConfig(lm_max_iter=8)
    graph, values = problem.to_gtsam()
    ref = levenberg_marquardt(graph, values, cfg=cfg)
    got = batched_levenberg_marquardt(problem, cfg=cfg)
    assert got.iterations == ref.iterations and got.converged == ref.converged
    assert got.error == pytest.approx(ref.error, rel=1e-9)
    np.testing.assert_allclose(got.x, problem.values_array(ref.values), atol=1e-8)
    assert got.error < problem.error(problem.x0)
    var = np.array([0, 4, 7])
    cov_ref = problem_marginals(problem, got.x, var, cfg=dataclasses.replace(cfg, backend="gtsam"))
    np.testing.assert_allclose(batched_marginals(problem, got.x, var), cov_ref, rtol=1e-7, atol=1e-12)


def test_unconstrained_variable_raises_in_both_paths():
    """A variable seen by one 1-D factor only has a singular marginal: both paths say so."""
    from socialfg.errors import ConvergenceError

    rng = np.random.default_rng(1)
    keys = np.array([gtsam.symbol("x", 0), gtsam.symbol("x", 1)], dtype=np.int64)
    x0 = np.array([[0.0, 0.0], [0.3, 0.2]])
    occ = OcclusionSurface(_blind(rng))
    p = Problem(keys, x0, [Point2Priors(np.array([0]), np.ones((1, 2)), 1.0), OcclusionFactors(np.array([1]), occ, 0.1)])
    res = solve_problem(p, cfg=GraphConfig())
    np.testing.assert_allclose(res.x[0], [1.0, 1.0], atol=1e-3)
    for backend in ("batched", "gtsam"):
        with pytest.raises(ConvergenceError):
            problem_marginals(p, res.x, np.array([1]), cfg=GraphConfig(backend=backend))


def test_hidden_partner_problem_same_on_both_paths():
    """The hand-made hypothesis graph of test_hypotheses through virtual_problem: the same optimum."""
    grid = GridSpec.around(np.zeros(2), half_size_m=4.0, cells_per_m=8.0)
    unseen = grid.centers()[..., 0] < -0.3
    blind = BlindSpotGrid(grid, unseen.astype(float), ~unseen)
    p, uvar = virtual_problem(np.array([7]), np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([0]),
                              np.array([[-1.6, 0.35]]), np.array([0]), _partner_surfaces(), OcclusionSurface(blind),
                              n_neighbours=3, r_max_m=5.0, occlusion_sigma_m=0.1)
    cfg = GraphConfig(lm_max_iter=50, lm_tol=1e-9)
    a = solve_problem(p, cfg=cfg)
    b = solve_problem(p, cfg=dataclasses.replace(cfg, backend="gtsam"))
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    assert np.linalg.norm(a.x[uvar[0]] - [-1.0, 0.0]) < 0.2


def _partner_surfaces():
    import importlib.util

    spec = importlib.util.spec_from_file_location("th", Path(__file__).with_name("test_hypotheses.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod._surfaces()


@pytest.fixture(scope="module")
def recorded_run():
    """A simulated robot in HERMES uo-180 (test part, learned detector): every scan's detections
    fed to two factor-graph trackers, batched and reference; the last frames kept for refinement."""
    from socialfg import api
    from socialfg.data import evaluation_part, load_scene
    from socialfg.evaluation.runner import select_robots
    from socialfg.graph.tracker import GraphTracker
    from socialfg.simulation import eval_frames, robot_frames

    cfg = load_config(None, {"evaluation.max_frames": 6})
    scene = load_scene(RAW / "HERMES/Corridor-1D/uo-180-180-180.txt", cfg=cfg.data)
    test = evaluation_part(scene.trajectories, cfg.data)
    rid = select_robots(test, n=1, ids=None, cfg=cfg, rng=np.random.default_rng(0), source="uo-180")[0]
    frames = eval_frames(scene.trajectories, rid, cfg=cfg, split_frame=int(test.frame.min()))
    model = api.load_model()
    surfaces = TieSurfaces.from_model(model.ties)
    ref_cfg = dataclasses.replace(cfg.graph, backend="gtsam")
    trackers = {"fg": GraphTracker(cfg.tracking, cfg.graph, cfg.ties, surfaces),
                "ref": GraphTracker(cfg.tracking, ref_cfg, cfg.ties, surfaces)}
    obs = list(robot_frames(scene.trajectories, scene.obstacles, rid, cfg=cfg, rng=np.random.default_rng(1),
                            frame_filter=frames, extra_trackers=trackers))
    return cfg, model, surfaces, obs


def test_tracker_same_tracks_on_recorded_frames(recorded_run):
    _, _, _, obs = recorded_run
    assert len(obs) >= 5
    coasting = 0
    for o in obs:
        a, b = o.beliefs["fg"].detections, o.beliefs["ref"].detections
        np.testing.assert_array_equal(a.track_id, b.track_id)
        np.testing.assert_allclose(a.pos, b.pos, atol=1e-6)
        np.testing.assert_allclose(a.vel, b.vel, atol=1e-6)
        coasting += len(a)
    assert coasting > 20  # a crowd, not an empty corridor


def test_refinement_same_hypotheses_on_recorded_frames(recorded_run):
    from socialfg.pipeline import tie_lookup
    from socialfg.pipeline.frame import impute_frame, walkable_mask, with_belief
    from socialfg.graph.hypotheses import refine_frame

    cfg, model, surfaces, obs = recorded_run
    lookup = tie_lookup(model.ties, cfg)
    n_virtual = 0
    for o in obs[-3:]:
        fobs = with_belief(o, "fg")
        wmask = walkable_mask(model, o)
        comm, _, hyps = impute_frame(fobs, model, lookup, cfg=cfg, rng=np.random.default_rng(2), walkable=wmask,
                                     gate=False)  # the refinement is under test, not the gate
        out = {}
        for backend in ("batched", "gtsam"):
            gcfg = dataclasses.replace(cfg.graph, backend=backend)
            out[backend] = refine_frame(fobs.history, fobs.strong, comm.labels, hyps, surfaces, o.blind, cfg=gcfg,
                                        r_max_m=cfg.ties.r_max_m, covariances=True, walkable=wmask)
        for a, b in zip(out["batched"].hypotheses, out["gtsam"].hypotheses):
            assert a.h == b.h
            assert a.error == pytest.approx(b.error, rel=1e-8, abs=1e-10)
            np.testing.assert_allclose(a.pos, b.pos, atol=1e-7)
            np.testing.assert_allclose(a.cov, b.cov, rtol=1e-6, atol=1e-10)
            n_virtual += len(a)
    assert n_virtual > 0


def test_lockstep_many_equals_each_problem_alone():
    """Problems of different sizes, start errors and iteration counts solved in lockstep give,
    each, what it gives alone (own damping, acceptance, stopping)."""
    from socialfg.graph.batched import levenberg_marquardt_many, marginals_many

    rng = np.random.default_rng(8)
    problems = [_random_problem(rng, robust=r) for r in ("huber", "cauchy", "none", "huber")]
    problems[3].x0[:] = problems[3].x0 + rng.normal(0, 2.0, problems[3].x0.shape)  # far start: more iterations
    settled = Problem(problems[0].keys[:1], np.ones((1, 2)), [Point2Priors(np.array([0]), np.ones((1, 2)), 1.0)])
    problems.append(settled)  # zero error: 0 iterations
    cfg = GraphConfig(lm_max_iter=12)
    many = levenberg_marquardt_many(problems, cfg=cfg)
    alone = [batched_levenberg_marquardt(p, cfg=cfg) for p in problems]
    assert len({r.iterations for r in alone}) > 1  # the lockstep really has to keep them apart
    for a, b in zip(many, alone):
        assert (a.iterations, a.converged) == (b.iterations, b.converged)
        # equal up to rounding: a stacked LAPACK solve rounds differently from a single one, and
        # the Cauchy problem amplifies it (1e-8 in x, 1e-10 in the error on one CPU, below both on the one it was written on)
        assert a.error == pytest.approx(b.error, rel=1e-8, abs=1e-14)
        np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    var = [np.array([0, 2]), np.array([1]), np.array([5, 6]), np.array([3]), np.array([0])]
    for got, p, r, v in zip(marginals_many(problems, many, var), problems, many, var):
        np.testing.assert_allclose(got, batched_marginals(p, r.x, v), rtol=1e-8, atol=1e-14)


def test_chain_solver_equals_sparse_lu_on_a_recorded_window():
    """The tracker window's chain solver (socialfg.graph.chain) gives SuperLU's step, for every
    damping, on a window with ties between coasting tracks (uo-300, the densest run)."""
    from socialfg.graph import tracker as tracker_mod
    from socialfg.graph.batched import NormalEquations
    from socialfg.graph.chain import HAVE_NUMBA

    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    from socialfg.data import evaluation_part, load_scene
    from socialfg.evaluation.runner import select_robots
    from socialfg.simulation import eval_frames, robot_frames

    cfg = load_config(None, {"evaluation.max_frames": 3})
    scene = load_scene(RAW / "HERMES/Corridor-1D/uo-300-300-300.txt", cfg=cfg.data)
    test = evaluation_part(scene.trajectories, cfg.data)
    rid = select_robots(test, n=1, ids=None, cfg=cfg, rng=np.random.default_rng(0), source="uo-300")[0]
    frames = eval_frames(scene.trajectories, rid, cfg=cfg, split_frame=int(test.frame.min()))
    from socialfg import api

    surfaces = TieSurfaces.from_model(api.load_model().ties)
    seen: list[Problem] = []
    original = tracker_mod.window_problem

    def spy(*a, **k):
        seen.append(original(*a, **k))
        return seen[-1]

    tracker_mod.window_problem = spy
    try:
        trk = tracker_mod.GraphTracker(cfg.tracking, cfg.graph, cfg.ties, surfaces)
        list(robot_frames(scene.trajectories, scene.obstacles, rid, cfg=cfg, rng=np.random.default_rng(1),
                          frame_filter=frames, extra_trackers={"fg": trk}))
    finally:
        tracker_mod.window_problem = original
    tied = [p for p in seen if any(isinstance(f, TieFactors) for f in p.factors) and 2 * p.n > 400]
    assert tied, "no window with ties"
    for p in tied[-3:]:
        chain, lu = NormalEquations(p, dense=False), NormalEquations(p, dense=False, chain=False)
        assert chain.triplets and not lu.triplets
        (hc, gc), (hl, gl) = chain(p.x0), lu(p.x0)
        np.testing.assert_allclose(gc, gl, rtol=1e-12)
        for lam in (1e-5, 1e-3, 10.0):
            ref = lu.solve(hl, gl, lam)
            np.testing.assert_allclose(chain.solve(hc, gc, lam), ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
