"""README table: Vanilla-MOT vs the factor-graph tracker (issue 4), MOT metrics on HERMES.

Per dataset: learn the tie model on the training split, replace test-split robots one at a time
(seeded draw), and feed every scan's detections (learned detector) to several trackers at once,
so they see identical input:

- ``vanilla``: the paper's CA Kalman tracker (Vanilla-MOT);
- ``cv``: the fg tracker's front end alone (CV model, occlusion-aware deletion, no graph);
- ``fg_motion``: the fg tracker without tie factors (window graph of detections and WNOA motion);
- ``fg``: the factor-graph tracker (``socialfg.graph.tracker.GraphTracker``).

Scores: MOTA, MOTP, IDF1, ID switches against every person within the LiDAR range (hidden ones
included) and against the visible ones. Runtime: about 1 minute per robot on one core. Tuning runs score validation robots
(``--set evaluation.split=validation``; the table itself the test part).

    python experiments/table_tracking.py --out results/tracking
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from socialfg.config import load_config, to_dict
from socialfg.data import evaluation_part, load_scene, training_part
from socialfg.evaluation.io import write_json
from socialfg.evaluation.perception import PerceptionLog, perception_scores
from socialfg.evaluation.runner import select_robots
from socialfg.simulation import eval_frames, robot_frames
from socialfg.graph.build import TieSurfaces
from socialfg.graph.tracker import GraphTracker, front_end_config
from socialfg.ties import learn_tie_model
from socialfg.tracking import VanillaMOT

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402

HERMES = [n for n in DATASETS if n.startswith("HERMES")]
TRACKERS = ("vanilla", "cv", "fg_motion", "fg")


def make_trackers(cfg, surfaces: TieSurfaces, names) -> dict:
    """The extra trackers (beside the simulation's own Vanilla-MOT) by name."""
    out = {}
    if "cv" in names:
        out["cv"] = VanillaMOT(front_end_config(cfg.tracking, cfg.graph))
    if "fg_motion" in names:
        out["fg_motion"] = GraphTracker(cfg.tracking, cfg.graph, cfg.ties, None)
    if "fg" in names:
        out["fg"] = GraphTracker(cfg.tracking, cfg.graph, cfg.ties, surfaces)
    return out


def run_dataset(path: Path, *, cfg, robots: int, max_frames: int, names) -> dict:
    # 1. Load, split, learn the ties on the training split.
    scene = load_scene(path, cfg=cfg.data)
    train = training_part(scene.trajectories, cfg.data)
    test = evaluation_part(scene.trajectories, cfg.data, cfg.evaluation.split)  # validation when tuning
    surfaces = TieSurfaces.from_model(learn_tie_model(train, cfg=cfg.ties))
    root = np.random.default_rng(cfg.seed)
    _, r_robots, r_eval = root.spawn(3)
    ids = select_robots(test, n=robots, ids=None, cfg=cfg, rng=r_robots, source=str(path))
    split = int(test.frame.min())
    ecfg = dataclasses.replace(cfg, evaluation=dataclasses.replace(cfg.evaluation, max_frames=max_frames))
    logs, ms = [], {n: [] for n in names}
    # 2. One robot at a time; every tracker sees the same detections.
    for rid, rr in zip(ids, r_eval.spawn(len(ids))):
        frames = eval_frames(scene.trajectories, rid, cfg=ecfg, split_frame=split)
        log = PerceptionLog()
        extra = make_trackers(cfg, surfaces, names)
        t0 = time.perf_counter()
        for obs in robot_frames(scene.trajectories, scene.obstacles, rid, cfg=cfg, rng=rr, frame_filter=frames,
                                on_frame=log, extra_trackers=extra):
            for n in names:
                key = "tracking" if n == "vanilla" else f"tracking_{n}"
                if key in obs.timing_ms:
                    ms[n].append(obs.timing_ms[key])
        logs.append(log)
        print(f"  robot {rid}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    # 3. Pooled MOT scores.
    scores = perception_scores(logs, detector=cfg.detection.detector)
    return {"robots": ids, "tracking": scores["tracking"], "tracking_visible": scores["tracking_visible"],
            "ms_per_frame": {n: float(np.median(v)) if v else None for n, v in ms.items()}}


def markdown(rows: dict) -> str:
    lines = ["| dataset | tracker | MOTA | MOTP (m) | IDF1 | ID switches | ms/frame |", "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        for trk, s in r["tracking"].items():
            ms = r["ms_per_frame"].get(trk)
            lines.append(f"| {name} | {trk} | {s['mota']:.3f} | {s['motp']:.3f} | {s['idf1']:.3f} | "
                         f"{s['id_switches']} | {'' if ms is None else f'{ms:.1f}'} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--max-frames", type=int, default=20, help="evaluated frames per robot (0.4 s apart)")
    ap.add_argument("--datasets", type=str, default=None, help="comma-separated names (default: HERMES runs)")
    ap.add_argument("--trackers", type=str, default=",".join(TRACKERS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. graph.motion_qc=0.1 (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("results/tracking"))
    ap.add_argument("--quick", action="store_true", help="uo-180 only, 2 robots, 8 frames")
    args = ap.parse_args(argv)
    overrides = {"seed": args.seed}
    for kv in args.set:
        k, _, v = kv.partition("=")
        try:
            overrides[k] = json.loads(v)
        except json.JSONDecodeError:
            overrides[k] = v  # a string value, e.g. evaluation.split=validation
    cfg = load_config(args.config, overrides)
    names = [n for n in args.trackers.split(",") if n]
    datasets = args.datasets.split(",") if args.datasets else HERMES
    robots, frames = (2, 8) if args.quick else (args.robots, args.max_frames)
    if args.quick:
        datasets = ["HERMES uo-180-180-180"]
    rows = {}
    for name in datasets:
        print(name, file=sys.stderr)
        rows[name] = run_dataset(DATASETS[name], cfg=cfg, robots=robots, max_frames=frames, names=names)
        print(json.dumps({name: {t: round(s["idf1"], 3) for t, s in rows[name]["tracking"].items()}}))
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "tracking.json", {"seed": cfg.seed, "robots": robots, "max_frames": frames,
                                            "config": to_dict(cfg), "rows": rows})
    (args.out / "tracking.md").write_text(markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
