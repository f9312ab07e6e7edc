"""Orchestration: learn a social model on the training split, evaluate robots on the test split.

Methods (paper §Baselines, §Performance Evaluation):
- ``vanilla``: occupancy of the detections alone (no assumption about occluded people).
- ``pcf``: the detections completed by pair-correlation point synthesis (Öztireli & Gross 2012;
  :mod:`socialfg.imputation.pcf`), the paper's second baseline.
- ``ties``: detections plus the virtual agents of each hypothesis of Algorithm 1.
- ``fg``: the tracks smoothed over the window in a GTSAM graph with their ties, plus each
  hypothesis' virtual agents re-optimised with tie and occlusion factors (``socialfg.graph``).
- ``fg_offline``: as ``fg``, on the tracks of the offline smoother (:mod:`socialfg.pipeline.smoother`),
  which reads every scan of the robot's run first (hindsight; never the ground truth).
Ground truth enters only here, for scoring (and, on the *training* split, to fit the calibration).
"""
from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config, to_dict
from socialfg.data import eligible_agents, evaluation_part, training_part, validation_part
from socialfg.errors import InputError
from socialfg.evaluation.executor import Backend, run_tasks
from socialfg.evaluation.kde import occupancy_kde
from socialfg.evaluation.metrics import (
    hidden_match_counts,
    hidden_people,
    local_density,
    occupancy_cross_entropy,
    occupancy_mse,
    occupied_cells,
    reliability_counts,
)
from socialfg.evaluation.perception import PerceptionLog, perceived_run, perception_scores
from socialfg.imputation.pcf import PcfModel, learn_pcf, pcf_impute
from socialfg.imputation.chance import uniform_placement
from socialfg.learning import for_methods, learn_model
from socialfg.pipeline import fg_frame, impute_frame, tie_lookup
from socialfg.pipeline.frame import walkable_mask
from socialfg.sensing import occlusion_classes
from socialfg.simulation import FrameObservation, eval_frames
from socialfg.ties import learn_tie_model
from socialfg.ties.lookup import TieLookup
from socialfg.types import (
    Calibration,
    Hypothesis,
    OccupancyGrid,
    Scene,
    SocialModel,
    Trajectories,
)

log = logging.getLogger(__name__)

METHODS = ("vanilla", "pcf", "ties", "fg", "fg_offline", "uniform")
DENSITY_RADIUS_M = 3.0  # crowd density = people per m^2 within this radius of the robot

# progress(stage, total) -> advance(n): the CLI passes tqdm bars, the library stays silent.
Progress = Callable[[str, int], Callable[[int], None]]


def _no_progress(stage: str, total: int) -> Callable[[int], None]:
    return lambda n=1: None


@dataclass
class Example:
    """One frame kept for the report figure (the one with the most hidden people)."""

    robot: int
    obs: FrameObservation
    occupancy: OccupancyGrid
    hypotheses: list[Hypothesis]
    hidden: NDArray
    n_hidden: int


@dataclass
class EvaluationResult:
    summary: dict[str, Any]
    rows: list[dict[str, Any]]
    example: Example | None = None
    model: SocialModel | None = None
    per_robot: list[dict[str, Any]] = field(default_factory=list)
    perception: dict[int, PerceptionLog] = field(default_factory=dict)
    config: Config | None = None  # the resolved config of the run (its methods included)


def select_robots(test: Trajectories, *, n: int | None, ids: list[int] | None, cfg: Config,
                  rng: np.random.Generator, source: str) -> list[int]:
    """The robots to evaluate: explicit ``ids`` (checked) or ``n`` drawn (seeded) among the eligible."""
    elig = eligible_agents(test, min_duration_s=cfg.evaluation.min_robot_duration_s)
    if ids:
        present = set(int(i) for i in np.unique(test.agent_id))
        for i in ids:
            if i not in present:
                lo, hi = (int(test.agent_id.min()), int(test.agent_id.max())) if len(test) else (0, 0)
                raise InputError(f"robot id {i} is not in the test split of {source} (test ids range {lo}..{hi})")
        return [int(i) for i in ids]
    if len(elig) == 0:
        raise InputError(f"{source}: no test-split person is observed for {cfg.evaluation.min_robot_duration_s} s")
    n = min(n or cfg.evaluation.robots, len(elig))
    return sorted(int(i) for i in rng.choice(elig, size=n, replace=False))


def _xent_label(obs: FrameObservation, hidden: NDArray, *, cfg: Config) -> tuple[NDArray, NDArray]:
    """Cross-entropy and reliability targets: cells near a hidden person; the unseen cells within r_nav."""
    grid = obs.blind.grid
    label = occupied_cells(grid, obs.gt_pos[hidden], radius_m=cfg.evaluation.match_radius_m)
    c = grid.centers()
    near = np.hypot(c[..., 0] - obs.robot_pos[0], c[..., 1] - obs.robot_pos[1]) <= cfg.imputation.r_nav_m
    return label, near & (obs.blind.p_unseen >= 0.5)


RELIABILITY_BINS = np.linspace(0.0, 1.0, 11)


def _hypothesis_rows(method: str, base: dict[str, Any], agents: NDArray, hyps: list[Hypothesis], pi: NDArray,
                     unseen: NDArray, obs: FrameObservation, hidden: NDArray, xent: tuple[NDArray, NDArray], *,
                     cfg: Config, kept: NDArray | None = None) -> list[dict[str, Any]]:
    """One row per hypothesis: occupancy of ``agents`` plus its virtual agents against pi.

    ``xent`` is the frame's (label, mask) of :func:`_xent_label`, computed once per frame.

    ``hidden`` marks the people Vanilla-MOT's tracks miss (the same set for every method); a
    method's guesses at them are its virtual agents plus ``kept``: the tracks it holds that
    Vanilla-MOT has not (the fg tracker's occluded tracks).
    """
    rows = []
    kept = np.zeros((0, 2)) if kept is None else kept
    label, xmask = xent
    for hyp in hyps:
        pts = np.concatenate([agents, hyp.pos]) if len(hyp) else agents
        pi_h = occupancy_kde(pts, obs.blind.grid, sigma_m=cfg.evaluation.kernel_sigma_m)
        guesses = np.concatenate([kept, hyp.pos]) if len(kept) else hyp.pos
        m, nh, nv = hidden_match_counts(obs.gt_pos[hidden], guesses, robot_pos=obs.robot_pos,
                                        r_nav_m=cfg.imputation.r_nav_m, radius_m=cfg.evaluation.match_radius_m)
        rows.append(dict(base, method=method, h=hyp.h, mse=occupancy_mse(pi, pi_h),
                         mse_unseen=occupancy_mse(pi, pi_h, mask=unseen),
                         xent=occupancy_cross_entropy(label, pi_h, mask=xmask),
                         n_virtual=len(hyp), n_matched=m, n_hidden=nh, n_virtual_nav=nv))
    return rows


def _fg_rows(rows: list[dict[str, Any]], base: dict[str, Any], obs: FrameObservation, model: SocialModel,
             lookup: TieLookup, surfaces, pi: NDArray, unseen: NDArray, hidden: NDArray,
             xent: tuple[NDArray, NDArray], *, cfg: Config, rng: np.random.Generator,
             tracker: str = "fg", walkable=None) -> dict[str, float]:
    """Rows of method ``fg`` or ``fg_offline`` (``tracker``; :func:`fg_frame`, ``walkable`` the
    frame's walkable prior already read); returns its timings. Its tracks that Vanilla-MOT does
    not hold count as guesses of the hidden people."""
    ref, _, times = fg_frame(obs, model, lookup, surfaces, cfg=cfg, rng=rng, tracker=tracker, walkable=walkable)
    if tracker != "fg":
        times = {f"{k}_{tracker}": v for k, v in times.items()}
    kept = None
    if tracker in obs.beliefs and len(ref.agent_pos):
        base_pos = obs.detections.pos
        if len(base_pos):
            d = np.linalg.norm(ref.agent_pos[:, None] - base_pos[None], axis=-1).min(axis=1)
            kept = ref.agent_pos[d > cfg.evaluation.match_radius_m]
        else:
            kept = ref.agent_pos
    rows.extend(_hypothesis_rows(tracker, base, ref.agent_pos, ref.hypotheses, pi, unseen, obs, hidden, xent,
                                 cfg=cfg, kept=kept))
    return times


def evaluate_robot(
    traj: Trajectories, scene: Scene, robot_id: int, model: SocialModel, *, cfg: Config,
    methods: tuple[str, ...], rng: np.random.Generator, split_frame: int, end_frame: int | None = None,
    advance: Callable[[int], None] = lambda n=1: None, pcf_model: PcfModel | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any], Example | None, PerceptionLog]:
    """Evaluate one robot: rows per (frame, method, hypothesis), occlusion, timing, perception log.

    ``pcf_model`` (the target PCF of the training split) is required for method ``pcf``.
    """
    lookup = tie_lookup(model.ties, cfg)
    frames = eval_frames(traj, robot_id, cfg=cfg, split_frame=split_frame, end_frame=end_frame)
    rows: list[dict[str, Any]] = []
    occluded: list[NDArray] = []
    timing: dict[str, list[float]] = {}
    best: Example | None = None
    r_sim, r_imp = rng.spawn(2)
    imp_rngs = iter(r_imp.spawn(max(1, len(frames))))
    sigma = cfg.evaluation.kernel_sigma_m
    fg_rngs = iter(r_imp.spawn(max(1, len(frames))))
    pcf_rngs = iter(r_imp.spawn(max(1, len(frames))))
    reliab = [np.zeros(len(RELIABILITY_BINS) - 1) for _ in range(4)]  # sum q, positives, cells, sum pi_hidden
    if "pcf" in methods and pcf_model is None:
        raise InputError("method 'pcf' needs a PCF model (evaluate() learns it on the training split)")
    off_rngs = iter(r_imp.spawn(max(1, len(frames))))
    uni_rngs = iter(r_imp.spawn(max(1, len(frames))))  # spawned last: the other methods' draws stay
    surfaces = None
    offline = "fg_offline" in methods
    if "fg" in methods or offline:
        from socialfg.graph.build import TieSurfaces

        surfaces = TieSurfaces.from_model(model.ties)
    observations, plog, history, smoother_ms = perceived_run(
        traj, scene.obstacles, robot_id, frames, surfaces, cfg=cfg, rng=r_sim, fg=surfaces is not None,
        offline=offline)
    for obs in observations:
        times = dict(obs.timing_ms)
        det = obs.detections
        grid = obs.blind.grid
        unseen = obs.blind.p_unseen >= 0.5
        t0 = time.perf_counter()
        pi = occupancy_kde(obs.gt_pos, grid, sigma_m=sigma)
        hidden = hidden_people(obs.gt_pos, det.pos, radius_m=cfg.evaluation.match_radius_m)
        dens = local_density(obs.robot_pos, obs.gt_pos, radius_m=DENSITY_RADIUS_M)
        in_range = np.linalg.norm(obs.gt_pos - obs.robot_pos, axis=1) <= cfg.sensing.range_max_m
        sub = obs.n_subtended > 0
        occluded.append(1.0 - obs.visible_frac[sub])
        base = dict(robot=robot_id, frame=obs.frame, t=obs.t, n_detected=len(det),
                    n_gt_in_range=int(in_range.sum()), n_hidden_in_range=int((hidden & in_range).sum()),
                    density=dens)
        pi_det = occupancy_kde(det.pos, grid, sigma_m=sigma)
        xent = _xent_label(obs, hidden, cfg=cfg)
        label, xmask = xent
        if "vanilla" in methods:
            m, nh, nv = hidden_match_counts(obs.gt_pos[hidden], np.zeros((0, 2)), robot_pos=obs.robot_pos,
                                            r_nav_m=cfg.imputation.r_nav_m, radius_m=cfg.evaluation.match_radius_m)
            rows.append(dict(base, method="vanilla", h=0, mse=occupancy_mse(pi, pi_det),
                             mse_unseen=occupancy_mse(pi, pi_det, mask=unseen),
                             xent=occupancy_cross_entropy(label, pi_det, mask=xmask),
                             n_virtual=0, n_matched=m, n_hidden=nh, n_virtual_nav=nv))
        wmask = walkable_mask(model, obs)  # read once: pcf, Alg. 1 and fg use the same prior
        if "pcf" in methods:
            tp = time.perf_counter()
            hyps_p = pcf_impute(det, obs.blind, pcf_model, robot_pos=obs.robot_pos, cfg=cfg.pcf,
                                r_nav_m=cfg.imputation.r_nav_m, hypotheses=cfg.imputation.hypotheses,
                                rng=next(pcf_rngs), walkable=wmask, min_separation_m=cfg.imputation.min_separation_m,
                                sensor_sigma_m=cfg.imputation.sensor_sigma_m)
            times["pcf"] = 1e3 * (time.perf_counter() - tp)
            rows.extend(_hypothesis_rows("pcf", base, det.pos, hyps_p, pi, unseen, obs, hidden, xent, cfg=cfg))
        if "ties" in methods or "fg" in methods or offline or "uniform" in methods:
            _, occ, hyps = impute_frame(obs, model, lookup, cfg=cfg, rng=next(imp_rngs), walkable=wmask,
                                         timing=times)
            for acc, v in zip(reliab, reliability_counts(occ.q, label, mask=xmask, bins=RELIABILITY_BINS)):
                acc += v
            # what q is calibrated to estimate: the hidden people's own occupancy map (kernel target)
            pi_hidden = occupancy_kde(obs.gt_pos[hidden], grid, sigma_m=sigma)
            reliab[3] += reliability_counts(occ.q, pi_hidden, mask=xmask, bins=RELIABILITY_BINS)[1]
            if "ties" in methods:
                rows.extend(_hypothesis_rows("ties", base, det.pos, hyps, pi, unseen, obs, hidden, xent, cfg=cfg))
            if "uniform" in methods:  # Alg. 1's counts at chance positions: what q's placement adds
                hyps_u = uniform_placement(occ, [len(hy) for hy in hyps], robot_pos=obs.robot_pos,
                                           r_nav_m=cfg.imputation.r_nav_m,
                                           min_separation_m=cfg.imputation.min_separation_m,
                                           sensor_sigma_m=cfg.imputation.sensor_sigma_m, rng=next(uni_rngs))
                rows.extend(_hypothesis_rows("uniform", base, det.pos, hyps_u, pi, unseen, obs, hidden, xent,
                                             cfg=cfg))
            if "fg" in methods:
                times.update(_fg_rows(rows, base, obs, model, lookup, surfaces, pi, unseen, hidden, xent, cfg=cfg,
                                      rng=next(fg_rngs), walkable=wmask))
            if offline:
                times["smoother"] = smoother_ms
                times.update(_fg_rows(rows, base, obs, model, lookup, surfaces, pi, unseen, hidden, xent, cfg=cfg,
                                      rng=next(off_rngs), tracker="fg_offline", walkable=wmask))
            n_hid = int((hidden & in_range).sum())
            if best is None or n_hid > best.n_hidden:
                best = Example(robot_id, obs, occ, hyps, hidden, n_hid)
        times["evaluation"] = 1e3 * (time.perf_counter() - t0) - sum(
            times.get(k, 0.0) for k in ("imputation", "communities", "graph", "fg_imputation", "pcf", "smoother",
                                        "graph_fg_offline", "fg_imputation_fg_offline"))
        times["total"] = sum(times.values())
        for k, v in times.items():
            timing.setdefault(k, []).append(v)
        advance(1)
    occ_all = np.concatenate(occluded) if occluded else np.zeros(0)
    extra = {"occluded": occ_all.tolist(), "timing": timing, "n_frames": len(frames),
             "reliability": [r.tolist() for r in reliab]}
    return rows, extra, best, plog


def summarize(rows: list[dict[str, Any]], methods: tuple[str, ...]) -> dict[str, Any]:
    """Per-method MSE (mean over frames of the mean over hypotheses), recall, precision, virtual count."""
    out: dict[str, Any] = {}
    for meth in methods:
        rs = [r for r in rows if r["method"] == meth]
        if not rs:
            continue
        by_frame: dict[tuple, list] = {}
        for r in rs:
            by_frame.setdefault((r["robot"], r["frame"]), []).append(r)
        mse = float(np.mean([np.mean([r["mse"] for r in g]) for g in by_frame.values()]))
        mse_u = float(np.mean([np.mean([r["mse_unseen"] for r in g]) for g in by_frame.values()]))
        xent = float(np.mean([np.mean([r.get("xent", np.nan) for r in g]) for g in by_frame.values()]))
        matched = sum(r["n_matched"] for r in rs)
        hidden = sum(r["n_hidden"] for r in rs)
        virt = sum(r["n_virtual_nav"] for r in rs)
        out[meth] = {
            "mse": mse,
            "mse_unseen": mse_u,
            "cross_entropy": xent,
            "hidden_recall": matched / hidden if hidden else 0.0,
            "hidden_precision": (matched / virt) if virt else None,
            "n_virtual_mean": float(np.mean([r["n_virtual"] for r in rs])),
        }
    return out


def _reliability_summary(acc: NDArray) -> dict[str, Any]:
    """Reliability diagram of the ties' q(x) over the unseen cells within r_nav: per bin the mean
    predicted q, the frequency of a hidden person within the match radius, and the mean occupancy
    map of the hidden people (the kernel target q is calibrated to estimate)."""
    sq, pos, n, occ = acc
    ok = n > 0
    per = lambda v: np.where(ok, v / np.maximum(n, 1), np.nan).tolist()  # noqa: E731
    return {"bin_edges": RELIABILITY_BINS.tolist(), "n_cells": n.astype(int).tolist(),
            "predicted": per(sq), "frequency": per(pos), "occupancy": per(occ)}


@dataclass(frozen=True)
class _RobotJob:
    """What every robot of a run shares (sent to each worker once; see :mod:`.executor`)."""

    traj: Trajectories
    scene: Scene
    model: SocialModel
    cfg: Config
    methods: tuple[str, ...]
    split_frame: int
    end_frame: int
    pcf_model: PcfModel | None


def _robot_task(job: _RobotJob, task: tuple[int, np.random.Generator]):
    """One robot of :func:`evaluate` on any backend (module-level: pickled by reference)."""
    rid, rng = task
    return evaluate_robot(job.traj, job.scene, rid, job.model, cfg=job.cfg, methods=job.methods, rng=rng,
                          split_frame=job.split_frame, end_frame=job.end_frame, pcf_model=job.pcf_model)


def evaluate(
    scene: Scene,
    *,
    cfg: Config,
    methods: tuple[str, ...] | None = None,
    n_robots: int | None = None,
    robot_ids: list[int] | None = None,
    model: SocialModel | None = None,
    progress: Progress = _no_progress,
    cache_dir: Path | None = None,
    backend: Backend | None = None,
) -> EvaluationResult:
    """Learn (or take) a social model on the training split and evaluate robots of the test split.

    Args:
        scene: the loaded dataset.
        cfg: configuration (its ``seed`` makes the run deterministic).
        methods: subset of ``METHODS`` (default: ``cfg.evaluation.methods``).
        n_robots / robot_ids: how many robots to draw (seeded), or which ids.
        model: a model to use instead of learning one from the training split.
        progress: progress-bar factory (see ``Progress``): frames in a serial run, robots in a
            parallel one.
        cache_dir: if given, each robot's result is stored there (atomically) as soon as it is
            done, and reused by a rerun whose key (:func:`.cache.run_key`: data contents, model,
            detector, code, config) is the same (resume after an interruption).
        backend: where the robots run (:class:`.executor.Backend`; default this process). Each
            robot has its own random stream: results do not depend on the backend.
    Returns:
        EvaluationResult with the ``summary.json`` content, per-row records and a report example.
    """
    from socialfg.config import check_config
    from socialfg.evaluation import cache as rcache

    methods = tuple(cfg.evaluation.methods if methods is None else methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(METHODS)}")
    if not methods:
        raise InputError(f"no method to evaluate; choose from {', '.join(METHODS)}")
    cfg = check_config(replace(cfg, evaluation=replace(cfg.evaluation, methods=methods)))  # what the run did
    backend = backend or Backend()
    root = np.random.default_rng(cfg.seed)
    r_model, r_robots, r_eval = root.spawn(3)
    traj = scene.trajectories
    train = training_part(traj, cfg.data)
    test = evaluation_part(traj, cfg.data, cfg.evaluation.split)  # the test part, or validation when tuning
    if len(test) == 0 or len(train) == 0:
        raise InputError(f"{scene.path}: too few frames for a {cfg.data.train_fraction:.0%} train split")
    split_frame = int(test.frame.min())
    end_frame = int(test.frame.max()) + 1
    robots = select_robots(test, n=n_robots, ids=robot_ids, cfg=cfg, rng=r_robots, source=scene.path or scene.name)
    if model is None and ("ties" in methods or "fg" in methods or "fg_offline" in methods):
        learn_cfg = for_methods(cfg, methods)  # only the tracker calibrations this run's methods use
        model = rcache.cached_model(cache_dir, learn_cfg, scene, lambda: learn_model(
            train, scene, cfg=learn_cfg, rng=r_model, progress=progress, validation=validation_part(traj, cfg.data)))
    elif model is None:
        model = SocialModel(learn_tie_model(train, cfg=cfg.ties), Calibration())
    pcf_model = None
    if "pcf" in methods:  # the model's own PCF target (a 'socialfg ties' model), else this training split's
        pcf_model = model.pcf if model.pcf is not None else learn_pcf(
            train, cfg=cfg.pcf, cells_per_m=cfg.sensing.cells_per_m, walkable_dilate_m=cfg.imputation.walkable_dilate_m,
            obstacles=scene.obstacles)
    key = rcache.run_key(cfg, methods=methods, scene=scene, model=model, pcf_model=pcf_model)
    robot_rngs = r_eval.spawn(len(robots))
    results: dict[int, tuple] = {}  # robot index -> (rows, extra, example, perception log)
    for i, rid in enumerate(robots):
        hit = rcache.load_entry(cache_dir, rid, key) if cache_dir is not None else None
        if hit is not None:
            results[i] = hit
    todo = [i for i in range(len(robots)) if i not in results]
    job = _RobotJob(traj, scene, model, cfg, methods, split_frame, end_frame, pcf_model)
    if backend.parallel:
        advance = progress("robots", len(robots))
        advance(len(robots) - len(todo))
    else:
        frames_of = {i: len(eval_frames(traj, robots[i], cfg=cfg, split_frame=split_frame, end_frame=end_frame))
                     for i in range(len(robots))}
        advance = progress("evaluate", sum(frames_of.values()))
        advance(sum(frames_of[i] for i in results))

    def finished(k: int, result: tuple) -> None:
        i = todo[k]
        results[i] = result
        if cache_dir is not None:
            rcache.store_entry(cache_dir, robots[i], key, result)
        advance(1 if backend.parallel else result[1]["n_frames"])

    run_tasks(_robot_task, job, [(robots[i], robot_rngs[i]) for i in todo], backend=backend, on_result=finished)
    return _assemble(scene, cfg, methods, model, robots, [results[i] for i in range(len(robots))])


def _assemble(scene: Scene, cfg: Config, methods: tuple[str, ...], model: SocialModel, robots: list[int],
              results: list[tuple]) -> EvaluationResult:
    """The run's summary from its robots' results, in robot order (independent of how they ran)."""
    rows: list[dict[str, Any]] = []
    occluded: list[float] = []
    timing: dict[str, list[float]] = {}
    best: Example | None = None
    per_robot = []
    reliab = np.zeros((4, len(RELIABILITY_BINS) - 1))
    logs: list[PerceptionLog] = []
    for rid, (r_rows, extra, ex, plog) in zip(robots, results):
        logs.append(plog)
        rows.extend(r_rows)
        occluded.extend(extra["occluded"])
        reliab += np.asarray(extra.get("reliability", np.zeros_like(reliab)))
        for k, v in extra["timing"].items():
            timing.setdefault(k, []).extend(v)
        if ex is not None and (best is None or ex.n_hidden > best.n_hidden):
            best = ex
        robot_summary = summarize(r_rows, methods)
        dens = [r["density"] for r in r_rows]
        per_robot.append({"robot": rid, "n_frames": extra["n_frames"],
                          "density_mean": float(np.mean(dens)) if dens else 0.0,
                          "methods": robot_summary})
    frames_seen = {(r["robot"], r["frame"]): r["density"] for r in rows}
    summary = {
        "dataset": scene.name,
        "data_path": scene.path,
        "format": scene.format,
        "seed": cfg.seed,
        "config": to_dict(cfg),
        "robots": robots,
        "n_frames": len(frames_seen),
        "density_mean": float(np.mean(list(frames_seen.values()))) if frames_seen else 0.0,
        "density_radius_m": DENSITY_RADIUS_M,
        "methods": summarize(rows, methods),
        "occlusion": occlusion_classes(np.asarray(occluded)),
        "reliability": _reliability_summary(reliab),
        "timing_ms": {k: float(np.median(v)) for k, v in timing.items()},
        **perception_scores(logs, detector=cfg.detection.detector),
        "model": {"n_strong": model.ties.n_strong, "n_absent": model.ties.n_absent,
                  "calibration": model.calibration_summary()},
        "per_robot": per_robot,
    }
    return EvaluationResult(summary, rows, best, model, per_robot, dict(zip(robots, logs)), cfg)
