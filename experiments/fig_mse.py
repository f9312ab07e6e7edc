"""Paper Fig. Pred-results-MSE, extended: occupancy MSE per robot trajectory sorted by crowd density.

For HERMES (every bundled run) and ETH (seq_eth, seq_hotel): learn on the first 55 %, fit the gate
on 55-70 % (the protocol's validation part), draw robots in the last 30 % (seeded), and score on
the same robots and frames:

- ``vanilla`` (Vanilla-MOT's tracks), ``pcf`` (pair-correlation synthesis), ``ties`` (Alg. 1 with
  the imputation gate, the default) and ``fg`` (factor-graph tracker + refined hypotheses);
- ``ties_ungated``: ``ties`` with ``imputation.gate = false`` (the paper's always-impute method).

Per method: MSE, MSE on unseen cells, cross-entropy of the occupancy map on the unseen cells within
r_nav, hidden-person recall and precision, run time per frame; the ties' reliability diagram. The
``/ vanilla`` column says ``worse`` or ``better`` where the per-robot paired MSE difference is
beyond the robots' noise (one-sided 95 % Student bound, :mod:`socialfg.evaluation.paired`).
Writes ``fig_mse.png`` (MSE per robot), ``fig_mse.csv`` (per robot and method), ``fig_reliability.png``,
``table.json`` / ``table.md`` (the README table), one ``summary_<dataset>.json`` per run and
``config.json``. Runtime: about 12 minutes in one process (7 with ``--workers 2``); datasets are resumable (per robot) and run in
parallel with ``--workers N`` (local processes, one dataset per task) or ``--scheduler ADDRESS`` (a Dask
cluster); the results do not depend on it. ``--quick``: 2 robots, 6 frames, 1 dataset per family.

    python experiments/fig_mse.py --out results/figures/fig_mse --workers 2
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from socialfg.config import Config, load_config, merge_config, to_dict
from socialfg.data import load_scene
from socialfg.evaluation.executor import run_tasks
from socialfg.evaluation.io import write_csv, write_json
from socialfg.evaluation.paired import paired_verdict
from socialfg.evaluation.perception import PerceptionLog, perception_scores
from socialfg.evaluation.runner import evaluate
from socialfg.plotting.figures import plot_reliability
from socialfg.plotting.report import new_figure, plot_mse_per_robot, save_figure

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, add_parallel_args, backend_of  # noqa: E402

DEFAULT = [n for n in DATASETS if n.startswith("HERMES")] + ["ETH seq_eth", "ETH seq_hotel"]
METHODS = ("vanilla", "pcf", "ties", "fg")
TIME_KEYS = {"vanilla": (), "pcf": ("pcf",), "ties": ("communities", "imputation"),
             "fg": ("tracking_fg", "fg_imputation", "graph")}


def _row(name: str, summary: dict, method: str, src: str) -> dict:
    m = summary["methods"][src]
    ms = sum(summary["timing_ms"].get(k, 0.0) for k in TIME_KEYS.get(src, ()))
    return {"dataset": name, "method": method, "frames": summary["n_frames"], "mse": m["mse"],
            "mse_unseen": m["mse_unseen"], "cross_entropy": m["cross_entropy"], "recall": m["hidden_recall"],
            "precision": m["hidden_precision"], "n_virtual": m["n_virtual_mean"], "ms_per_frame": ms}


def verdict(per_robot: list[dict], dataset: str, method: str) -> str:
    """``worse`` / ``better`` than vanilla beyond the robots' noise, or "" (:mod:`socialfg.evaluation.paired`);
    a pooled "FAMILY (all runs)" row pairs every robot of the family's runs."""
    family = dataset.removesuffix(" (all runs)") if dataset.endswith(" (all runs)") else None
    mine = [r for r in per_robot if (r["dataset"].startswith(family) if family else r["dataset"] == dataset)]
    ref = {(r["dataset"], r["robot"]): r["mse"] for r in mine if r["method"] == "vanilla"}
    pairs = [(r["mse"], ref[(r["dataset"], r["robot"])]) for r in mine
             if r["method"] == method and (r["dataset"], r["robot"]) in ref]
    return paired_verdict(*zip(*pairs)) if pairs and method != "vanilla" else ""  # < 2 robots: ""


def markdown(rows: list[dict], per_robot: list[dict]) -> str:
    fmt = lambda x, p=3: "–" if x is None else f"{x:.{p}f}"  # noqa: E731
    lines = ["| dataset | method | MSE | / vanilla | MSE unseen | cross-entropy | recall | precision | virtual | "
             "ms/frame |", "|---|---|---|---|---|---|---|---|---|---|"]
    van = {r["dataset"]: r["mse"] for r in rows if r["method"] == "vanilla"}  # pooled rows: recall not pooled
    for r in rows:
        ratio = f"{r['mse'] / van[r['dataset']]:.3f} {verdict(per_robot, r['dataset'], r['method'])}".strip()
        lines.append(f"| {r['dataset']} | {r['method']} | {r['mse']:.4f} | {ratio} | "
                     f"{r['mse_unseen']:.4f} | {r['cross_entropy']:.3f} | {fmt(r['recall'], 2)} | "
                     f"{fmt(r['precision'], 2)} | {r['n_virtual']:.1f} | {r['ms_per_frame']:.1f} |")
    return "\n".join(lines) + "\n"


def tracking_markdown(rows: list[dict]) -> str:
    lines = ["| dataset | tracker | MOTA | MOTP (m) | IDF1 | ID switches | ms/frame |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['dataset']} | {r['tracker']} | {r['mota']:.3f} | {r['motp']:.3f} | {r['idf1']:.3f} | "
                     f"{r['id_switches']} | {r['ms_per_frame']:.1f} |")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class DatasetJob:
    cfg: Config
    ungated: Config
    robots: int
    out: Path


def run_dataset(job: DatasetJob, name: str) -> dict:
    """One dataset of the figure (a task of :func:`socialfg.evaluation.executor.run_tasks`): the four
    methods and the ungated ties on the same robots, its files into ``out/datasets``."""
    cfg, out = job.cfg, job.out
    done = out / "datasets"
    slug = name.replace(" ", "_")
    # 1. All four methods on the same robots, frames and detections (resumable per robot).
    scene = load_scene(DATASETS[name], cfg=cfg.data)
    res = evaluate(scene, cfg=cfg, methods=METHODS, n_robots=job.robots, cache_dir=out / "cache" / slug)
    write_json(out / f"summary_{slug}.json", res.summary)
    d_rows = [_row(name, res.summary, m, m) for m in METHODS]
    # 2. The paper's ungated ties on the same robots.
    res_u = evaluate(scene, cfg=job.ungated, methods=("ties",), robot_ids=res.summary["robots"],
                     cache_dir=out / "cache" / f"{slug}-ungated")
    d_rows.append(_row(name, res_u.summary, "ties_ungated", "ties"))
    d_robot = [{"dataset": name, "robot": r["robot"], "density": r["density_mean"], "method": m, "mse": v["mse"]}
               for r in res.per_robot for m, v in r["methods"].items()]
    d_robot += [{"dataset": name, "robot": r["robot"], "density": r["density_mean"], "method": "ties_ungated",
                 "mse": r["methods"]["ties"]["mse"]} for r in res_u.per_robot]
    d_trk = [{"dataset": name, "tracker": trk, **sc,
              "ms_per_frame": res.summary["timing_ms"].get("tracking" if trk == "vanilla" else f"tracking_{trk}", 0.0)}
             for trk, sc in res.summary["tracking"].items()]
    for rid, log in res.perception.items():
        log.save(done / f"{slug}_perception_robot{rid}.npz")
    write_json(done / f"{slug}.json", {"rows": d_rows, "per_robot": d_robot, "tracking": d_trk,
                                       "reliability": res.summary["reliability"],
                                       "gate_min_density": res.summary["model"]["calibration"]["gate_min_density"]})
    return {name: {r["method"]: round(r["mse"], 5) for r in d_rows}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--hypotheses", type=int, default=10)
    ap.add_argument("--datasets", type=str, default=None, help="comma-separated names (default: HERMES + ETH)")
    ap.add_argument("--out", type=Path, default=Path("results/figures/fig_mse"))
    ap.add_argument("--quick", action="store_true", help="2 robots, 6 frames, H = 3, uo-180 and seq_eth")
    ap.add_argument("--rerun", action="store_true", help="recompute datasets already finished in --out")
    add_parallel_args(ap, tasks="datasets")
    args = ap.parse_args(argv)
    backend = backend_of(args)
    robots, frames, hyps = (2, 6, 3) if args.quick else (args.robots, args.max_frames, args.hypotheses)
    cfg = load_config(args.config, {"seed": args.seed, "evaluation.max_frames": frames,
                                    "imputation.hypotheses": hyps})
    names = args.datasets.split(",") if args.datasets else DEFAULT
    if args.quick:
        names = ["HERMES uo-180-180-180", "ETH seq_eth"]
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "config.json", {"seed": cfg.seed, "robots": robots, "config": to_dict(cfg),
                                          "workers": args.workers, "backend": backend.kind})
    done = args.out / "datasets"
    todo = [n for n in names if args.rerun or not (done / f"{n.replace(' ', '_')}.json").exists()
            or not any(done.glob(f"{n.replace(' ', '_')}_perception_robot*.npz"))]
    # finished by an earlier (or a parallel) run are skipped; each dataset is one task (model learning
    # included), so the datasets run in parallel on the backend; results do not depend on it
    # largest recordings first (a longest-first schedule keeps both workers busy to the end)
    todo.sort(key=lambda n: -Path(DATASETS[n]).stat().st_size)
    job = DatasetJob(cfg, merge_config(cfg, {"imputation": {"gate": False}}), robots, args.out)
    run_tasks(run_dataset, job, todo, backend=backend,
              on_result=lambda i, r: print(json.dumps(r), flush=True))
    # The report covers every dataset finished so far, in the order of DATASETS.
    rows, per_robot, reliab, tracking = [], [], {}, []
    for name in DATASETS:
        f = done / f"{name.replace(' ', '_')}.json"
        if f.exists():
            d = json.loads(f.read_text())
            rows += d["rows"]
            per_robot += d["per_robot"]
            tracking += d["tracking"]
            reliab[name] = d["reliability"]
    # Pooled per family: frame-weighted MSEs, MOT metrics over every robot of the family's runs.
    for fam in ("HERMES", "ETH"):
        fam_rows = [r for r in rows if r["dataset"].startswith(fam)]
        if not fam_rows:
            continue
        for m in dict.fromkeys(r["method"] for r in fam_rows):
            rs = [r for r in fam_rows if r["method"] == m]
            w = np.array([r["frames"] for r in rs], dtype=float)
            pooled = {k: float(np.average([r[k] for r in rs], weights=w)) for k in
                      ("mse", "mse_unseen", "cross_entropy", "n_virtual", "ms_per_frame")}
            rows.append({"dataset": f"{fam} (all runs)", "method": m, "frames": int(w.sum()), **pooled,
                         "recall": None, "precision": None})
        logs = [PerceptionLog.load(f) for name in DATASETS if name.startswith(fam)
                for f in sorted(done.glob(f"{name.replace(' ', '_')}_perception_robot*.npz"))]
        if logs:
            sc = perception_scores(logs, detector=cfg.detection.detector)["tracking"]
            tracking += [{"dataset": f"{fam} (all runs)", "tracker": t, **v, "ms_per_frame": float(np.average(
                [r["ms_per_frame"] for r in tracking if r["tracker"] == t and r["dataset"].startswith(fam)]))}
                for t, v in sc.items()]
    # 3. Table, per-robot CSV, figures.
    write_json(args.out / "table.json", {"seed": cfg.seed, "robots": robots, "max_frames": frames,
                                         "hypotheses": hyps, "rows": rows, "reliability": reliab,
                                         "tracking": tracking})
    (args.out / "table.md").write_text(markdown(rows, per_robot))
    (args.out / "tracking.md").write_text(tracking_markdown(tracking))
    write_csv(args.out / "fig_mse.csv", per_robot, ["dataset", "robot", "density", "method", "mse"])
    groups = {"HERMES": [r for r in per_robot if r["dataset"].startswith("HERMES")],
              "ETH": [r for r in per_robot if r["dataset"].startswith("ETH")]}
    groups = {k: v for k, v in groups.items() if v}
    fig = new_figure(figsize=(6.5 * len(groups), 4.2))
    for i, (fam, rs) in enumerate(groups.items()):
        ax = fig.add_subplot(1, len(groups), i + 1)
        # robots of different runs share ids: key them by run
        plot_mse_per_robot(ax, [dict(r, robot=f"{r['dataset']}:{r['robot']}") for r in rs], log_y=True,
                           title=f"{fam}: MSE per robot trajectory, sorted by density")
    save_figure(fig, args.out / "fig_mse.png")
    fig = new_figure(figsize=(5.0, 4.5))
    plot_reliability(fig.add_subplot(1, 1, 1), reliab)
    save_figure(fig, args.out / "fig_reliability.png")
    print(markdown(rows, per_robot))
    print(tracking_markdown(tracking))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
