"""``socialfg bench``: per-stage wall time per frame at HERMES density (>= 30 people within 8 m).

Numbers are medians over frames on one core (the CLI re-executes itself with single-threaded
BLAS). The paper's own code, on this kind of machine at that density, takes 231 ms per frame in
all: LiDAR simulation 90 ms, blind-spot map 100 ms, imputation 31 ms per hypothesis.
"""
from __future__ import annotations

import platform
import time
from pathlib import Path
from collections.abc import Sequence
from typing import Any

import numpy as np

from socialfg.config import Config, merge_config
from socialfg.data import evaluation_part, load_scene, training_part, validation_part
from socialfg.evaluation.kde import occupancy_kde
from socialfg.learning import learn_model
from socialfg.pipeline import tie_lookup
from socialfg.simulation import eval_frames, robot_frames
from socialfg.types import Trajectories
from socialfg.imputation import impute, q_support, walkable_on_grid
from socialfg.ties import build_communities, find_communities
from socialfg.ties.territory import territory


CROWD_SIZES = (10, 30, 60, 100, 200)  # people within range in the synthetic crowds
CROWD_HYPOTHESES = (1, 10, 50)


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


def synthetic_crowd(n_people: int, *, rng: np.random.Generator, duration_s: float = 4.0, fps: float = 10.0,
                    radius_m: float = 7.5, min_separation_m: float = 0.5) -> Trajectories:
    """A crowd of ``n_people`` within ``radius_m`` of a robot (agent 0) walking +x at 1.2 m/s, for the
    scaling benchmark: everyone walks with the robot (so the count in range stays ``n_people``),
    half of them in side-by-side pairs 0.6 m apart (strong ties), at least ``min_separation_m``
    apart, with a small random walk on the velocity. Open space, no walls.

    Raises:
        InputError: the crowd does not fit at that separation.
    """
    from socialfg.errors import InputError

    pts: list[np.ndarray] = []
    tries = 0
    while len(pts) < n_people:
        tries += 1
        if tries > 200 * n_people + 1000:
            raise InputError(f"synthetic_crowd: {n_people} people do not fit within {radius_m} m at {min_separation_m} m")
        r, a = radius_m * np.sqrt(rng.uniform(0.03, 1.0)), rng.uniform(-np.pi, np.pi)
        cand = [np.array([r * np.cos(a), r * np.sin(a)])]
        if len(pts) < n_people - 1 and rng.random() < 0.5:
            cand.append(cand[0] + [0.0, 0.6])
        if all(np.linalg.norm(c) <= radius_m and np.linalg.norm(c) > 0.8 for c in cand) and all(
                np.min(np.linalg.norm(np.asarray(pts) - c, axis=1)) >= min_separation_m if pts else True for c in cand):
            pts.extend(cand)
    start = np.vstack([np.zeros((1, 2)), np.asarray(pts[:n_people])])
    n_frames = int(round(duration_s * fps)) + 1
    vel = np.tile([1.2, 0.0], (n_people + 1, 1))
    frames, ids, pos, vels = [], [], [], []
    p = start.copy()
    for f in range(n_frames):
        frames.append(np.full(n_people + 1, f)), ids.append(np.arange(n_people + 1))
        pos.append(p.copy()), vels.append(vel.copy())
        vel = vel + np.vstack([np.zeros((1, 2)), rng.normal(0.0, 0.02, (n_people, 2))])
        p = p + vel / fps
    cat = np.concatenate
    return Trajectories(cat(frames), cat(frames) / fps, cat(ids), cat(pos), cat(vels), fps, source=f"synthetic crowd {n_people}")


def _time(fn, *args, **kw) -> tuple[Any, float]:
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, 1e3 * (time.perf_counter() - t)


def _frame_samples(traj, obstacles, robot_frames_of, *, model, cfg: Config, hypotheses: Sequence[int],
                   rng: np.random.Generator, pcf_model=None, reference: bool = True) -> list[dict]:
    """One dict per evaluated frame: ``{(stage, H): (ms, reference ms or None)}`` plus the people in
    range. The factor-graph tracker and the refinement run twice, batched and on the reference
    path (GTSAM ``CustomFactor`` s), on the same input."""
    import dataclasses

    from socialfg.graph.build import TieSurfaces
    from socialfg.graph.hypotheses import refine_frame
    from socialfg.graph.tracker import GraphTracker
    from socialfg.imputation.pcf import pcf_impute

    lookup = tie_lookup(model.ties, cfg)
    surfaces = TieSurfaces.from_model(model.ties)
    ref_graph = dataclasses.replace(cfg.graph, backend="gtsam")
    out = []
    for rid, frames in robot_frames_of:
        trackers = {"fg": GraphTracker(cfg.tracking, cfg.graph, cfg.ties, surfaces)}
        if reference:
            trackers["fg_ref"] = GraphTracker(cfg.tracking, ref_graph, cfg.ties, surfaces)
        for obs in robot_frames(traj, obstacles, rid, cfg=cfg, rng=rng, frame_filter=frames, extra_trackers=trackers):
            t = obs.timing_ms
            rec: dict = {}
            for k in ("lidar", "blind_spot_map", "detection", "tracking", "tie_classes", "visibility"):
                if k in t:
                    rec[(k, None)] = (t[k], None)
            rec[("tracking_fg", None)] = (t.get("tracking_fg", 0.0), t.get("tracking_fg_ref") if reference else None)
            det = obs.detections
            wmask = walkable_on_grid(model.walkable, obs.blind.grid) if model.walkable is not None else None
            live = q_support(obs.blind, wmask, cfg.imputation)  # the cells impute_frame asks for
            comm, ms_comm = _time(build_communities, det.pos, det.vel, obs.strong, obs.blind.grid, cfg=cfg.communities,
                                  cells=live)
            ms_comm_ref = None
            if reference:  # the numpy kNN vote on the same cells
                t_ref = time.perf_counter()
                labels, cvel = find_communities(obs.strong, det.vel)
                territory(det.pos, det.vel, labels, len(cvel), obs.blind.grid, cfg=cfg.communities, compiled=False,
                          cells=live)
                ms_comm_ref = 1e3 * (time.perf_counter() - t_ref)
            rec[("communities_territory", None)] = (ms_comm, ms_comm_ref)
            for h in hypotheses:
                icfg = dataclasses.replace(cfg.imputation, hypotheses=h)
                seed = int(rng.integers(2**31))  # the fast and the reference imputation draw the same crowds
                (_, hyps), ms_imp = _time(impute, det, comm, obs.blind, lookup, model.calibration, robot_pos=obs.robot_pos,
                                          robot_heading=obs.robot_heading, cfg=icfg, walkable=wmask, rng=np.random.default_rng(seed))
                _, ms_kde = _time(lambda: [occupancy_kde(np.concatenate([det.pos, x.pos]), obs.blind.grid,
                                                         sigma_m=cfg.evaluation.kernel_sigma_m) for x in hyps])
                ms_imp_ref = None
                if reference:  # Alg. 1's numpy loop (the same draws: the same generator state)
                    ms_imp_ref = _time(impute, det, comm, obs.blind, lookup, model.calibration, robot_pos=obs.robot_pos,
                                       robot_heading=obs.robot_heading, cfg=dataclasses.replace(icfg, fast_kernel=False), walkable=wmask,
                                       rng=np.random.default_rng(seed))[1]
                rec[("imputation", h)] = (ms_imp, ms_imp_ref)
                rec[("evaluation_kde", h)] = (ms_kde, None)
                args = (obs.history, obs.strong, comm.labels, hyps, surfaces, obs.blind)
                kw = dict(r_max_m=cfg.ties.r_max_m, covariances=False, walkable=wmask)
                _, ms_g = _time(refine_frame, *args, cfg=cfg.graph, **kw)
                ms_ref = _time(refine_frame, *args, cfg=ref_graph, **kw)[1] if reference else None
                rec[("fg_graph", h)] = (ms_g, ms_ref)
                rec[("fg_graph_per_hypothesis", h)] = (ms_g / max(1, len(hyps)),
                                                        None if ms_ref is None else ms_ref / max(1, len(hyps)))
                if pcf_model is not None:
                    _, ms_pcf = _time(pcf_impute, det, obs.blind, pcf_model, robot_pos=obs.robot_pos, cfg=cfg.pcf,
                                      r_nav_m=cfg.imputation.r_nav_m, hypotheses=h, rng=rng, walkable=wmask,
                                      min_separation_m=cfg.imputation.min_separation_m)
                    rec[("pcf", h)] = (ms_pcf, None)
                base = sum(v[0] for (k, hh), v in rec.items() if hh is None and k != "tracking_fg")
                rec[("total_ties", h)] = (base + ms_imp + ms_kde, None)
                rec[("total_fg", h)] = (base - t.get("tracking", 0.0) + t.get("tracking_fg", 0.0) + ms_imp + ms_g, None)
            in_range = np.linalg.norm(obs.gt_pos - obs.robot_pos, axis=1) <= cfg.sensing.range_max_m
            out.append({"people": int(in_range.sum()), "stages": rec})
    return out


def _records(samples: list[dict], source: str) -> list[dict]:
    """Medians over frames per (stage, H): the issue-12 record format."""
    keys = sorted({k for s in samples for k in s["stages"]}, key=lambda k: (k[0], -1 if k[1] is None else k[1]))
    people = float(np.median([s["people"] for s in samples])) if samples else 0.0
    out = []
    for stage, h in keys:
        ms = [s["stages"][(stage, h)][0] for s in samples if (stage, h) in s["stages"]]
        ref = [s["stages"][(stage, h)][1] for s in samples if (stage, h) in s["stages"]]
        ref = [r for r in ref if r is not None]
        out.append({"stage": stage, "source": source, "people": people, "H": h,
                    "median_ms": round(float(np.median(ms)), 3), "p90_ms": round(float(np.percentile(ms, 90)), 3),
                    "reference_ms": round(float(np.median(ref)), 3) if ref else None})
    return out


def _peak_rss_mb() -> float:
    import resource

    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)  # Linux: KiB


def run_bench(data: str | Path, *, cfg: Config, n_frames: int = 30, hypotheses: int = 10,
              min_people: int = 30, crowd_sizes: Sequence[int] = CROWD_SIZES,
              crowd_hypotheses: Sequence[int] = CROWD_HYPOTHESES, crowd_frames: int = 4,
              reference: bool = True) -> dict[str, Any]:
    """Time every stage on ``n_frames`` recorded dense frames of ``data`` (H = ``hypotheses``) and on
    synthetic crowds of each size in ``crowd_sizes`` (H in ``crowd_hypotheses``); returns the
    JSON-able result: ``records`` (stage, source, people, H, median_ms, p90_ms, reference_ms),
    peak memory, and the recorded run's summary."""
    scene = load_scene(data, cfg=cfg.data)
    traj = scene.trajectories
    train, test = training_part(traj, cfg.data), evaluation_part(traj, cfg.data)
    rng = np.random.default_rng(cfg.seed)
    r_model, r_sim, r_crowd = rng.spawn(3)
    t0 = time.perf_counter()
    model = learn_model(train, scene, cfg=cfg, rng=r_model, validation=validation_part(traj, cfg.data))
    learn_s = time.perf_counter() - t0
    from socialfg.imputation.pcf import learn_pcf

    pcf_model = learn_pcf(train, cfg=cfg.pcf, cells_per_m=cfg.sensing.cells_per_m,
                          walkable_dilate_m=cfg.imputation.walkable_dilate_m, obstacles=scene.obstacles)
    dense = dense_frames(test, min_people=min_people, radius_m=cfg.sensing.range_max_m, ids=np.unique(test.agent_id))
    chosen, left = [], n_frames
    for rid, frames in sorted(dense.items(), key=lambda kv: -len(kv[1])):
        if left <= 0:
            break
        pick = frames[:: max(1, len(frames) // 10)][:left]
        chosen.append((rid, pick))
        left -= len(pick)
    recorded = _frame_samples(traj, scene.obstacles, chosen, model=model, cfg=cfg, hypotheses=[hypotheses], rng=r_sim,
                              pcf_model=pcf_model, reference=reference)
    records = _records(recorded, source=scene.name)
    memory = {"recorded": _peak_rss_mb()}
    import dataclasses

    from socialfg.types import Obstacles

    ccfg = merge_config(cfg, {"evaluation": {"max_frames": crowd_frames}})
    for n in crowd_sizes:
        crowd = synthetic_crowd(int(n), rng=r_crowd)
        frames = eval_frames(crowd, 0, cfg=ccfg)
        # open space: the recording's walkable prior does not apply there
        samples = _frame_samples(crowd, Obstacles(), [(0, frames)], model=dataclasses.replace(model, walkable=None),
                                 cfg=ccfg, hypotheses=crowd_hypotheses,
                                 rng=r_crowd, reference=reference)
        records += _records(samples, source=f"synthetic {int(n)}")
        memory[f"synthetic {int(n)}"] = _peak_rss_mb()
    return {
        "data": str(data), "frames": len(recorded), "hypotheses": hypotheses,
        "records": records, "peak_rss_mb": memory, "model_learning_s": round(learn_s, 2),
        "note": ("median ms per evaluated frame, one core; reference_ms: the same stage on the reference path "
                 "(GTSAM CustomFactors and the Python-driven LM) in the same run, same input; total_ties = the "
                 "ties pipeline (detector to evaluation kernels), total_fg = method fg (fg tracker and refinement "
                 "instead of Vanilla-MOT and the kernels)"),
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


SPEED_ROWS = (  # (stage, H, label, target ms or None) for the README's Speed table
    ("lidar", None, "LiDAR simulation (720 rays, legs)", None),
    ("blind_spot_map", None, "blind-spot map", None),
    ("detection", None, "learned detector", 3.0),
    ("tracking", None, "Vanilla-MOT step", None),
    ("tie_classes", None, "tie classes", None),
    ("communities_territory", None, "communities + territories", 2.0),
    ("imputation", 10, "imputation, H = 10", 5.0),
    ("evaluation_kde", 10, "evaluation kernels, H = 10", 2.0),
    ("total_ties", 10, "**method `ties`, whole frame, H = 10**", 10.0),
    ("tracking_fg", None, "factor-graph tracker, per scan", 10.0),
    ("fg_graph_per_hypothesis", 10, "`fg` re-optimisation per hypothesis", 2.0),
    ("total_fg", 10, "**method `fg`, whole frame, H = 10**", None),
    ("pcf", 10, "`pcf` baseline, H = 10", None),
)


def speed_markdown(result: dict) -> str:
    """The README's Speed tables from a :func:`run_bench` result: the recorded frames (with the
    reference path and the issue-12 target) and the synthetic crowds (time against crowd size)."""
    recs = result["records"]
    rec_src = next((r["source"] for r in recs if not str(r["source"]).startswith("synthetic")), None)
    get = {(r["source"], r["stage"], r["H"]): r for r in recs}
    lines = ["| stage | median ms | p90 ms | reference path ms | speed-up | target |", "|---|---|---|---|---|---|"]
    for stage, h, label, target in SPEED_ROWS:
        r = get.get((rec_src, stage, h))
        if r is None:
            continue
        ref, med = r["reference_ms"], r["median_ms"]
        ref_txt = "" if ref is None else f"{ref:.1f}"
        ratio = "" if ref is None else f"{ref / med:.1f}x"
        goal = "" if target is None else f"<= {target:g}"
        lines.append(f"| {label} | {med:.2f} | {r['p90_ms']:.2f} | {ref_txt} | {ratio} | {goal} |")
    sizes = sorted({int(r["people"]) for r in recs if str(r["source"]).startswith("synthetic")})
    if sizes:
        lines += ["", "| stage (H = 10) | " + " | ".join(f"{n} people" for n in sizes) + " |",
                  "|---|" + "---|" * len(sizes)]
        for stage, h, label, _ in SPEED_ROWS:
            cells = []
            for n in sizes:
                r = get.get((f"synthetic {n}", stage, h))
                cells.append("" if r is None else f"{r['median_ms']:.1f}" +
                             ("" if r["reference_ms"] is None else f" ({r['reference_ms']:.0f})"))
            if any(cells):
                lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_bench_outputs(result: dict, *, out=None, plot=None, markdown=None) -> list[Path]:
    """Write a bench result where asked, each file atomically: the JSON (``out``), the
    time-against-crowd-size plot (``plot``, PNG) and the README's Speed tables (``markdown``)."""
    from socialfg.io.writers import write_json, write_text

    written = []
    if out is not None:
        written.append(write_json(out, result))
    if plot is not None:
        from socialfg.plotting.figures import save_bench_scaling

        written.append(save_bench_scaling(result["records"], plot))
    if markdown is not None:
        written.append(write_text(markdown, speed_markdown(result)))
    return written
