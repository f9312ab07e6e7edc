"""Entry points on a dataset (a recorded crowd): evaluate simulated robots, learn the social model,
impute at one robot frame. The CLI commands ``evaluate``/``demo``, ``ties`` and ``impute`` call
these; they return what they wrote, and nothing else is written."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from socialfg.config import Config, to_dict
from socialfg.errors import InputError
from socialfg.io.writers import atomic_path, write_json, write_table
from socialfg.pipeline.recording import Progress, _no_progress
from socialfg.types import Scene, SocialModel


def run_rngs(cfg: Config) -> list[np.random.Generator]:
    """The three independent streams of a run from its seed: model learning, sensing, imputation."""
    return np.random.default_rng(cfg.seed).spawn(3)


def learn_on_training_split(scene: Scene, *, cfg: Config, progress: Progress = _no_progress) -> SocialModel:
    """The social model of ``scene``'s own training split (:func:`socialfg.learning.learn_model`)."""
    from socialfg.data import training_part, validation_part
    from socialfg.learning import learn_model

    train = training_part(scene.trajectories, cfg.data)
    return learn_model(train, scene, cfg=cfg, rng=run_rngs(cfg)[0], progress=progress,
                       validation=validation_part(scene.trajectories, cfg.data))


def with_own_walkable(model: SocialModel | None, scene: Scene, *, cfg: Config) -> SocialModel | None:
    """A given model (``--ties``) that carries no walkable prior, with ``scene``'s own, learned from
    its training part (:func:`socialfg.learning.with_scene_walkable`), as the transfer table
    evaluates a pooled model and ``smooth`` gives one its recording's tracks.

    Choice: without it a pooled model (the shipped default among them) treats every unseen cell
    of the window as walkable, walls and the space behind them included, and Algorithm 1 fills
    each hypothesis up to ``max_virtual``: measured on 5 validation robots of uo-300 (12 frames,
    H = 5), `ties` 2.44 x vanilla with 40 virtual agents per hypothesis. None stays None (the run
    learns its own model, walkable prior included)."""
    if model is None or model.walkable is not None:
        return model
    from socialfg.learning import with_scene_walkable

    return with_scene_walkable(model, scene, cfg=cfg)


#: Files of ``evaluate`` that a rerun replaces; any that this run does not write is removed.
EVALUATE_OUTPUTS = ("report.png", "mse_per_robot.png", "tracks.parquet", "tracks_*.parquet", "tracks/robot_*.txt",
                    "model.npz")


def model_source(path: str | Path | None, model: SocialModel | None,
                 used: SocialModel | None = None) -> dict[str, Any]:
    """What ``config.json`` records of a ``--ties`` model: its path, file hash, the model's tie
    bins and calibration, its own provenance and where the walkable prior came from (``used``: the
    model as run, see :func:`with_own_walkable`); ``{"learned": ...}`` when the run learns one."""
    if path is None:
        return {"learned": "the training split of the data (model.npz)"}
    from socialfg.evaluation.cache import file_digest

    out: dict[str, Any] = {"path": str(Path(path).resolve()), "sha256_16": file_digest(path)}
    if model is not None:
        t = model.ties
        out.update(r_edges_m=[float(t.r_edges[0]), float(t.r_edges[-1]), len(t.r_edges) - 1],
                   theta_bins=len(t.theta_edges) - 1, n_strong=int(t.n_strong), n_absent=int(t.n_absent),
                   calibration=model.calibration_summary(), provenance=model.provenance)
        run = used if used is not None else model
        out["walkable"] = ("the model's" if model.walkable is not None else
                           "the data's training part (the model has none)" if run.walkable is not None else None)
    return out


def evaluate_dataset(scene: Scene, *, cfg: Config, out: str | Path, methods: tuple[str, ...] | None = None,
                     n_robots: int | None = None, robot_ids: list[int] | None = None,
                     model: SocialModel | None = None, progress: Progress = _no_progress,
                     figures: bool = True, backend=None, ties_path: str | Path | None = None,
                     ) -> tuple[dict[str, Any], list[Path]]:
    """``socialfg evaluate``: :func:`socialfg.evaluation.runner.evaluate` (resumable from
    ``out/cache``; robots on ``backend``), then ``summary.json``, ``frames.parquet``, the track
    files, ``model.npz``, ``config.json`` and (``figures``) ``report.png`` and
    ``mse_per_robot.png`` into ``out``.

    ``out`` is checked first and locked for the run (:mod:`socialfg.io.outdir`); files of an
    earlier run that this one replaces but does not write are removed. ``ties_path`` (the
    ``--ties`` file of ``model``) is recorded in ``config.json``.

    Returns:
        The summary and the files written (only this run's).
    """
    from socialfg.evaluation.io import write_rows_parquet
    from socialfg.evaluation.perception import write_track_files
    from socialfg.evaluation.runner import evaluate
    from socialfg.io.outdir import OutputLock, prepare_out, remove_stale

    out = prepare_out(out)
    given = model
    model = with_own_walkable(model, scene, cfg=cfg)
    with OutputLock(out):
        t0 = time.time()
        res = evaluate(scene, cfg=cfg, methods=methods, n_robots=n_robots, robot_ids=robot_ids, model=model,
                       progress=progress, cache_dir=out / "cache", backend=backend)
        res.summary["wall_time_s"] = round(time.time() - t0, 2)
        cfg = res.config
        written = [write_json(out / "config.json", {"seed": cfg.seed, "config": to_dict(cfg),
                                                    "methods": list(cfg.evaluation.methods),
                                                    "model": model_source(ties_path, given, model)}),
                   write_json(out / "summary.json", res.summary), write_rows_parquet(out / "frames.parquet", res.rows)]
        trackers = sorted({n for log in res.perception.values() for n in log.trackers()})
        for name in trackers:
            written += write_track_files(res.perception, out, tracker=name)
        if res.model is not None:
            res.model.save(out / "model.npz")
            written.append(out / "model.npz")
        if figures:
            written += _evaluation_figures(out, res, scene)
        remove_stale([f for pat in EVALUATE_OUTPUTS for f in out.glob(pat)], written)
    return res.summary, written


def _evaluation_figures(out: Path, res, scene: Scene) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from socialfg.plotting import report as rp

    written = []
    table = {m: {"MSE": v["mse"], "MSE unseen": v["mse_unseen"], "recall": v["hidden_recall"],
                 "precision": v["hidden_precision"] if v["hidden_precision"] is not None else float("nan")}
             for m, v in res.summary["methods"].items()}
    ex = res.example
    if ex is not None:
        o = ex.obs
        rp.write_report_figure(
            out / "report.png", scan=o.scan, blind=o.blind, gt_pos=o.gt_pos, gt_visible=~ex.hidden,
            detections=o.detections, occ=ex.occupancy, hypotheses=ex.hypotheses[:3], gt_hidden=ex.hidden,
            obstacles=scene.obstacles, robot_pos=o.robot_pos, mse_table=table,
            title=f"{scene.name}: robot {ex.robot}, frame {o.frame}")
        written.append(out / "report.png")
    rows = [{"robot": r["robot"], "density": r["density_mean"], "method": m, "mse": v["mse"]}
            for r in res.per_robot for m, v in r["methods"].items()]
    if rows:
        fig = Figure(figsize=(6, 4))
        rp.plot_mse_per_robot(fig.add_subplot(1, 1, 1), rows)
        rp.save_figure(fig, out / "mse_per_robot.png")
        written.append(out / "mse_per_robot.png")
    return written


def learn_ties(scene: Scene, *, cfg: Config, out: str | Path,
               progress: Progress = _no_progress) -> tuple[dict[str, Any], list[Path]]:
    """``socialfg ties``: the social model of the training split (with the PCF baseline's target),
    saved with its provenance as ``model.npz``, plus ``ties.json`` and ``ties.png``."""
    import matplotlib

    from socialfg.data import training_part, validation_part
    from socialfg.learning import learn_model
    from socialfg.ties import tie_entropies

    train = training_part(scene.trajectories, cfg.data)
    model = learn_model(train, scene, cfg=cfg, rng=run_rngs(cfg)[0], progress=progress, pcf=True,
                        validation=validation_part(scene.trajectories, cfg.data))
    out = Path(out)
    model.save(out / "model.npz")
    ent = tie_entropies(model.ties)
    info = {"dataset": scene.name, "data_path": scene.path, "seed": cfg.seed, "config": to_dict(cfg),
            "n_strong": model.ties.n_strong, "n_absent": model.ties.n_absent, "entropy": ent,
            "calibration": model.calibration_summary(), "provenance": model.provenance}
    written = [out / "model.npz", write_json(out / "ties.json", info)]
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from socialfg.plotting import plot_tie_model, save_figure

    fig = Figure(figsize=(9, 4.5))
    plot_tie_model(fig, model.ties, title=scene.name, entropies=ent)
    save_figure(fig, out / "ties.png")
    written.append(out / "ties.png")
    return info, written


def impute_at(scene: Scene, robot_id: int, *, frame: int | None, model: SocialModel | None, cfg: Config,
              out: str | Path, progress: Progress = _no_progress) -> tuple[dict[str, Any], list[Path]]:
    """``socialfg impute``: run the simulated robot to ``frame`` (default: the middle of its test-split
    path), impute there, write ``hypotheses.npz`` (q, detections, each hypothesis) and ``impute.png``."""
    from socialfg.data import evaluation_part
    from socialfg.evaluation.metrics import hidden_people
    from socialfg.pipeline import impute_frame, tie_lookup
    from socialfg.simulation import robot_frames

    traj = scene.trajectories
    if not np.any(traj.agent_id == robot_id):
        raise InputError(f"robot id {robot_id} is not in {scene.path}")
    test = evaluation_part(traj, cfg.data)
    model = (with_own_walkable(model, scene, cfg=cfg) if model is not None
             else learn_on_training_split(scene, cfg=cfg, progress=progress))
    _, r_sim, r_imp = run_rngs(cfg)
    frames = traj.frame[traj.agent_id == robot_id]
    if frame is None:
        tf = frames[frames >= test.frame.min()] if len(test) else frames
        frame = int(tf[len(tf) // 2]) if len(tf) else int(frames[len(frames) // 2])
    if frame not in set(frames.tolist()):
        raise InputError(f"--frame {frame}: robot {robot_id} is not present then "
                         f"(its frames run {frames.min()}..{frames.max()})")
    obs = next(robot_frames(traj, scene.obstacles, robot_id, cfg=cfg, rng=r_sim, frame_filter=np.array([frame])))
    det = obs.detections
    _, occ, hyps = impute_frame(obs, model, tie_lookup(model.ties, cfg), cfg=cfg, rng=r_imp)
    out = Path(out)
    arrays = {"q": occ.q, "grid_origin": occ.grid.origin, "cells_per_m": occ.grid.cells_per_m,
              "detections": det.pos, "robot_pos": obs.robot_pos}
    for h in hyps:
        arrays[f"hyp{h.h}_pos"] = h.pos
        arrays[f"hyp{h.h}_vel"] = h.vel
    with atomic_path(out / "hypotheses.npz", ".npz") as tmp:
        np.savez_compressed(tmp, **arrays)
    written = [out / "hypotheses.npz",
               write_json(out / "config.json", {"seed": cfg.seed, "robot_id": robot_id, "frame": frame,
                                                "config": to_dict(cfg)})]
    hidden = hidden_people(obs.gt_pos, det.pos, radius_m=cfg.evaluation.match_radius_m)
    import matplotlib

    matplotlib.use("Agg")
    from socialfg.plotting import report as rp

    rp.write_report_figure(out / "impute.png", scan=obs.scan, blind=obs.blind, gt_pos=obs.gt_pos,
                           gt_visible=~hidden, detections=det, occ=occ, hypotheses=hyps[:3], gt_hidden=hidden,
                           obstacles=scene.obstacles, robot_pos=obs.robot_pos, mse_table={},
                           title=f"{scene.name}: robot {robot_id}, frame {frame}")
    written.append(out / "impute.png")
    info = {"frame": frame, "n_detected": len(det), "n_hidden": int(hidden.sum()), "n_virtual": [len(h) for h in hyps]}
    return info, written


def occlusion_severity(scene: Scene, *, cfg: Config, robots: int, frame_stride: int,
                       out: str | Path | None = None) -> tuple[dict[str, Any], list[Path]]:
    """``socialfg occlusion``: robots drawn (seeded) among everybody, each in-range person classified
    by the fraction of its rays occluded (paper §Occlusion Severity); ``out/occlusion.json``."""
    from socialfg.data import eligible_agents
    from socialfg.sensing import occlusion_classes, scene_occlusion

    rng = np.random.default_rng(cfg.seed)
    elig = eligible_agents(scene.trajectories, min_duration_s=cfg.evaluation.min_robot_duration_s)
    ids = rng.choice(elig, size=min(robots, len(elig)), replace=False) if len(elig) else []
    occ = scene_occlusion(scene.trajectories, scene.obstacles, [int(i) for i in ids], cfg=cfg.sensing,
                          frame_stride=frame_stride)
    result = {"dataset": scene.name, "robots": [int(i) for i in ids], "n_samples": int(len(occ)),
              **occlusion_classes(occ)}
    written = [write_json(Path(out) / "occlusion.json", result)] if out is not None else []
    return result, written


__all__ = ["occlusion_severity", "evaluate_dataset", "impute_at", "learn_on_training_split", "learn_ties", "run_rngs", "write_table"]
