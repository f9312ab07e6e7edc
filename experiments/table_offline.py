"""README table: offline smoothing with hindsight (``fg_offline``) against the online factor-graph
tracker (``fg``) on the dense HERMES runs (recorded-scans issue).

Per dataset: learn the social model on the training split, draw test-split robots (seeded), and
evaluate ``vanilla``, ``fg`` and ``fg_offline`` on the same robots and frames through
:func:`socialfg.evaluation.runner.evaluate` (the offline smoother reads every scan of the robot's
run, never the ground truth). Columns: IDF1, MOTA, HOTA and ID switches of the tracks against
everyone within LiDAR range (hidden people included); occupancy MSE relative to vanilla; hidden-
person recall and precision (a method's guesses = its virtual agents plus the tracks Vanilla-MOT
does not hold). Runtime: about 5 minutes per dataset at the defaults on one core.

    python experiments/table_offline.py --out results/offline [--robots 5] [--max-frames 20] [--quick]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from socialfg.config import load_config, to_dict
from socialfg.data import load_scene
from socialfg.evaluation.io import write_json
from socialfg.evaluation.runner import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, add_parallel_args, backend_of  # noqa: E402

DENSE = ["HERMES uo-180-180-180", "HERMES uo-300-300-300", "HERMES bo-360-090-090"]
METHODS = ("vanilla", "fg", "fg_offline")


def row(name: str, s: dict) -> dict:
    van = s["methods"]["vanilla"]["mse"]
    out = {"dataset": name, "robots": len(s["robots"]), "frames": s["n_frames"]}
    for m in ("fg", "fg_offline"):
        t, v = s["tracking"][m], s["methods"][m]
        out.update({f"{m}_idf1": t["idf1"], f"{m}_mota": t["mota"], f"{m}_hota": t.get("hota"),
                    f"{m}_idsw": t["id_switches"], f"{m}_mse_rel": v["mse"] / van if van else None,
                    f"{m}_recall": v["hidden_recall"], f"{m}_precision": v["hidden_precision"]})
    out["smoother_ms"] = s["timing_ms"].get("smoother")
    return out


def markdown(rows: list[dict]) -> str:
    lines = ["| dataset | IDF1 fg → fg_offline | MOTA | HOTA | ID switches | MSE / vanilla | hidden recall | "
             "hidden precision |", "|---|---|---|---|---|---|---|---|"]
    f = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    for r in rows:
        lines.append(f"| {r['dataset']} ({r['robots']} robots, {r['frames']} frames) "
                     f"| {f(r['fg_idf1'])} → {f(r['fg_offline_idf1'])} | {f(r['fg_mota'])} → {f(r['fg_offline_mota'])} "
                     f"| {f(r['fg_hota'])} → {f(r['fg_offline_hota'])} | {r['fg_idsw']} → {r['fg_offline_idsw']} "
                     f"| {f(r['fg_mse_rel'])} → {f(r['fg_offline_mse_rel'])} "
                     f"| {f(r['fg_recall'])} → {f(r['fg_offline_recall'])} "
                     f"| {f(r['fg_precision'])} → {f(r['fg_offline_precision'])} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/offline"))
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--datasets", default=",".join(DENSE))
    ap.add_argument("--quick", action="store_true", help="2 robots x 8 frames on uo-180 only")
    add_parallel_args(ap)
    args = ap.parse_args(argv)
    backend = backend_of(args)
    over = {"evaluation.max_frames": 8 if args.quick else args.max_frames}
    if args.seed is not None:
        over["seed"] = args.seed
    cfg = load_config(args.config, over)
    names = ["HERMES uo-180-180-180"] if args.quick else [n.strip() for n in args.datasets.split(",") if n.strip()]
    rows = []
    for name in names:
        # 1. one dataset: model on its training split, the same test robots and frames for every method
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        res = evaluate(scene, backend=backend, cfg=cfg, methods=METHODS, n_robots=2 if args.quick else args.robots,
                       cache_dir=args.out / "cache" / name.replace(" ", "_"))
        rows.append(row(name, res.summary))
        print(markdown(rows[-1:]), flush=True)
    # 2. the table and its numbers
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "table_offline.json", {"rows": rows, "config": to_dict(cfg), "seed": cfg.seed,
                                                 "robots": args.robots, "max_frames": over["evaluation.max_frames"]})
    (args.out / "table_offline.md").write_text(markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
