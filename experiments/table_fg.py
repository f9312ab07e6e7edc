"""Factor-graph refinement (method ``fg``) against ``ties`` and ``vanilla`` on the HERMES runs.

Same protocol as ``table_mse.py`` (learned detector, Vanilla-MOT tracks, test-split robots) with
fewer robots and frames, because ``fg`` re-optimises every hypothesis in GTSAM. Runtime: about
10 minutes on 2 cores.

    python experiments/table_fg.py --out results/fg
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from socialfg.config import load_config
from socialfg.data import load_scene
from socialfg.evaluation.io import write_json
from socialfg.evaluation.runner import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--hypotheses", type=int, default=10)
    ap.add_argument("--datasets", type=str, default=None, help="comma-separated names (default: HERMES runs)")
    ap.add_argument("--out", type=Path, default=Path("results/fg"))
    args = ap.parse_args(argv)
    cfg = load_config(args.config, {"seed": args.seed, "evaluation.max_frames": args.max_frames,
                                    "imputation.hypotheses": args.hypotheses})
    names = args.datasets.split(",") if args.datasets else [k for k in DATASETS if k.startswith("HERMES")]
    rows = []
    for name in names:
        # 1. Evaluate the three methods on the same robots and hypotheses.
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        slug = name.replace(" ", "_")
        res = evaluate(scene, cfg=cfg, methods=("vanilla", "ties", "fg"), n_robots=args.robots,
                       cache_dir=args.out / "cache" / slug)
        write_json(args.out / f"{slug}.json", res.summary)
        m = res.summary["methods"]
        row = {"dataset": name, "frames": res.summary["n_frames"], **{f"mse_{k}": v["mse"] for k, v in m.items()},
               **{f"recall_{k}": v["hidden_recall"] for k, v in m.items()},
               **{f"precision_{k}": v["hidden_precision"] for k, v in m.items()},
               "graph_ms": res.summary["timing_ms"].get("graph", 0.0), "impute_ms": res.summary["timing_ms"]["imputation"]}
        rows.append(row)
        print(json.dumps(row), flush=True)
    write_json(args.out / "fg.json", {"seed": args.seed, "robots": args.robots, "rows": rows})
    fmt = lambda x: "–" if x is None else f"{x:.2f}"  # noqa: E731
    lines = ["| dataset | frames | MSE vanilla | MSE ties | MSE fg | fg/ties | recall ties / fg | precision ties / fg | "
             "graph ms/frame (H=10) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['dataset']} | {r['frames']} | {r['mse_vanilla']:.4f} | {r['mse_ties']:.4f} | "
                     f"{r['mse_fg']:.4f} | {r['mse_fg'] / r['mse_ties']:.3f} | {r['recall_ties']:.2f} / "
                     f"{r['recall_fg']:.2f} | {fmt(r['precision_ties'])} / {fmt(r['precision_fg'])} | "
                     f"{r['graph_ms']:.0f} |")
    (args.out / "fg.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
