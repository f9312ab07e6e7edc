"""``socialfg bench``: per-stage wall time per frame at HERMES density (>= 30 people within 8 m).

Numbers are medians over frames on one core (the CLI re-executes itself with single-threaded
BLAS). The paper's own code, on this kind of machine at that density, takes 231 ms per frame in
all: LiDAR simulation 90 ms, blind-spot map 100 ms, imputation 31 ms per hypothesis.
"""
from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from socialfg.config import Config, merge_config
from socialfg.data import evaluation_part, load_scene, training_part, validation_part
from socialfg.evaluation.kde import occupancy_kde
from socialfg.learning import learn_model
from socialfg.pipeline import tie_lookup
from socialfg.simulation import robot_frames
from socialfg.imputation import impute, walkable_on_grid
from socialfg.ties import build_communities


def dense_frames(traj, *, min_people: int, radius_m: float, ids) -> dict[int, np.ndarray]:
    """Per robot id, its frames with at least ``min_people`` others within ``radius_m``."""
    out: dict[int, np.ndarray] = {}
    for rid in ids:
        rows = np.flatnonzero(traj.agent_id == rid)
        keep = []
        for r in rows:
            sl = traj.frame_slice(int(traj.frame[r]))
            d = np.linalg.norm(traj.pos[sl] - traj.pos[r], axis=1)
            if int(np.sum(d <= radius_m)) - 1 >= min_people:
                keep.append(int(traj.frame[r]))
        if keep:
            out[int(rid)] = np.array(keep)
    return out


def run_bench(data: str | Path, *, cfg: Config, n_frames: int = 30, hypotheses: int = 10,
              min_people: int = 30) -> dict[str, Any]:
    """Time every stage on ``n_frames`` dense frames; returns the JSON-able result."""
    cfg = merge_config(cfg, {"imputation": {"hypotheses": hypotheses}})
    scene = load_scene(data, cfg=cfg.data)
    traj = scene.trajectories
    train, test = training_part(traj, cfg.data), evaluation_part(traj, cfg.data)
    rng = np.random.default_rng(cfg.seed)
    r_model, r_sim, r_imp = rng.spawn(3)
    t0 = time.perf_counter()
    model = learn_model(train, scene, cfg=cfg, rng=r_model, validation=validation_part(traj, cfg.data))
    learn_s = time.perf_counter() - t0
    lookup = tie_lookup(model.ties, cfg)
    from socialfg.graph.build import TieSurfaces
    from socialfg.graph.hypotheses import refine_frame
    from socialfg.graph.tracker import GraphTracker
    from socialfg.imputation.pcf import learn_pcf, pcf_impute

    surfaces = TieSurfaces.from_model(model.ties)
    pcf_model = learn_pcf(train, cfg=cfg.pcf, cells_per_m=cfg.sensing.cells_per_m,
                          walkable_dilate_m=cfg.imputation.walkable_dilate_m, obstacles=scene.obstacles)
    dense = dense_frames(test, min_people=min_people, radius_m=cfg.sensing.range_max_m, ids=np.unique(test.agent_id))
    timings: dict[str, list[float]] = {}
    people, virtual, n_det = [], [], []
    done = 0
    for rid, frames in sorted(dense.items(), key=lambda kv: -len(kv[1])):
        if done >= n_frames:
            break
        frames = frames[:: max(1, len(frames) // 10)][: n_frames - done]
        fg_tracker = GraphTracker.from_config(cfg, surfaces)
        for obs in robot_frames(traj, scene.obstacles, rid, cfg=cfg, rng=r_sim, frame_filter=frames,
                                extra_trackers={"fg": fg_tracker}):
            t = dict(obs.timing_ms)
            det = obs.detections
            a = time.perf_counter()
            comm = build_communities(det.pos, det.vel, obs.strong, obs.blind.grid, cfg=cfg.communities)
            b = time.perf_counter()
            wmask = walkable_on_grid(model.walkable, obs.blind.grid) if model.walkable is not None else None
            _, hyps = impute(det, comm, obs.blind, lookup, model.calibration, robot_pos=obs.robot_pos,
                             cfg=cfg.imputation, walkable=wmask, rng=r_imp)
            c = time.perf_counter()
            for h in hyps:
                occupancy_kde(np.concatenate([det.pos, h.pos]), obs.blind.grid, sigma_m=cfg.evaluation.kernel_sigma_m)
            d = time.perf_counter()
            refine_frame(obs.history, obs.strong, comm.labels, hyps, surfaces, obs.blind, cfg=cfg.graph,
                         r_max_m=cfg.ties.r_max_m, covariances=False, walkable=wmask)
            e = time.perf_counter()
            pcf_impute(det, obs.blind, pcf_model, robot_pos=obs.robot_pos, cfg=cfg.pcf, r_nav_m=cfg.imputation.r_nav_m,
                       hypotheses=len(hyps), rng=r_imp, walkable=wmask, min_separation_m=cfg.imputation.min_separation_m)
            f = time.perf_counter()
            t.update(pcf=1e3 * (f - e), pcf_per_hypothesis=1e3 * (f - e) / max(1, len(hyps)),
                     communities_territory=1e3 * (b - a), imputation=1e3 * (c - b),
                     imputation_per_hypothesis=1e3 * (c - b) / max(1, len(hyps)), evaluation_kde=1e3 * (d - c),
                     fg_graph=1e3 * (e - d), fg_graph_per_hypothesis=1e3 * (e - d) / max(1, len(hyps)))
            t["total"] = sum(v for k, v in t.items() if not k.endswith("per_hypothesis")
                             and k not in ("fg_graph", "pcf", "tracking_fg"))
            for k, v in t.items():
                timings.setdefault(k, []).append(v)
            in_range = np.linalg.norm(obs.gt_pos - obs.robot_pos, axis=1) <= cfg.sensing.range_max_m
            people.append(int(in_range.sum()))
            n_det.append(len(det))
            virtual.append(float(np.mean([len(h) for h in hyps])) if hyps else 0.0)
            done += 1
    return {
        "data": str(data), "frames": done, "hypotheses": hypotheses,
        "people_within_8m_median": float(np.median(people)) if people else 0.0,
        "detections_median": float(np.median(n_det)) if n_det else 0.0,
        "virtual_agents_per_hypothesis_mean": float(np.mean(virtual)) if virtual else 0.0,
        "ms_per_frame_median": {k: round(float(np.median(v)), 3) for k, v in timings.items()},
        "ms_per_frame_p90": {k: round(float(np.percentile(v, 90)), 3) for k, v in timings.items()},
        "model_learning_s": round(learn_s, 2),
        "note": "total = the ties pipeline; it excludes fg_graph and tracking_fg (method fg) and pcf (baseline)",
        "paper_reference_ms": {"lidar": 90, "blind_spot_map": 100, "imputation_per_hypothesis": 31, "total": 231},
        "machine": platform.processor() or platform.machine(),
    }


def run_smooth_bench(bag: str | Path, *, cfg: Config, scan_topic: str = "/scan",
                     odom_topic: str | None = "/odom") -> dict[str, Any]:
    """``socialfg smooth --bag`` end to end (default model, no animation) on one core: wall time,
    scans, and the median ms per scan of each stage (``summary.json``'s ``time_ms_per_scan``)."""
    import tempfile

    from socialfg import api

    model = api.load_model()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        s = api.smooth_bag(bag, scan_topic=scan_topic, odom_topic=odom_topic, model=model, cfg=cfg, out=out,
                           animation="none")
        wall = time.perf_counter() - t0
    return {"bag": str(bag), "scans": s["scans"], "wall_s": round(wall, 2), "ms_per_scan": round(1e3 * wall / s["scans"], 1),
            "stages_ms_per_scan": {k: round(v, 2) for k, v in s["time_ms_per_scan"].items()},
            "people_tracked": s["people_tracked"], "machine": platform.processor() or platform.machine()}
