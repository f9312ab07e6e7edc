"""README table: vanilla vs ties occupancy MSE (paper Fig. Pred-results-MSE) per bundled dataset.

Runs ``socialfg.evaluation.runner.evaluate`` (learn on the first 55 %, gate on 55-70 %, robots
from the last 30 %)
for every bundled dataset and writes one summary per dataset and a
markdown table. Two ablations per dataset on the same robots: "no ties" (``imputation.tie_evidence =
false``: q calibrated on the cell's context features alone) and "tie product only"
(``imputation.context_features = false``: q calibrated on the paper's tie product alone).
Runtime: about 25 minutes for all bundled datasets on one core.

    python experiments/table_mse.py --out results/mse
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from socialfg.config import load_config, merge_config
from socialfg.data import load_scene
from socialfg.evaluation.io import write_json, write_rows_parquet
from socialfg.evaluation.runner import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, add_parallel_args, backend_of  # noqa: E402

DEFAULT = list(DATASETS)
ABLATIONS = {"no_ties": {"imputation": {"tie_evidence": False}},
             "ties_only": {"imputation": {"context_features": False}}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--max-frames", type=int, default=40)
    ap.add_argument("--hypotheses", type=int, default=10)
    ap.add_argument("--datasets", type=str, default=None, help="comma-separated names (default: all bundled)")
    ap.add_argument("--out", type=Path, default=Path("results/mse"))
    ap.add_argument("--quick", action="store_true", help="2 robots, 8 frames, H = 3")
    ap.add_argument("--no-ablations", action="store_true", help="only vanilla and ties (e.g. for configs/paper.toml)")
    add_parallel_args(ap)
    args = ap.parse_args(argv)
    backend = backend_of(args)
    robots, frames, hyp = (2, 8, 3) if args.quick else (args.robots, args.max_frames, args.hypotheses)
    cfg = load_config(args.config, {"seed": args.seed, "evaluation.max_frames": frames,
                                    "imputation.hypotheses": hyp})
    names = args.datasets.split(",") if args.datasets else DEFAULT
    rows = []
    for name in names:
        t0 = time.time()
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        slug = name.replace(" ", "_").replace("/", "_")
        res = evaluate(scene, backend=backend, cfg=cfg, n_robots=robots, cache_dir=args.out / "cache" / slug)
        res.summary["wall_time_s"] = round(time.time() - t0, 1)
        write_json(args.out / f"{slug}.json", res.summary)
        write_rows_parquet(args.out / f"{slug}.parquet", res.rows)
        m = res.summary["methods"]
        # Ablations on the same robots: q without the ties (context features only), and q from the
        # tie product alone (the paper's evidence, calibrated, no context features).
        abl = {}
        for tag, over in ({} if args.no_ablations else ABLATIONS).items():
            r_abl = evaluate(scene, backend=backend, cfg=merge_config(cfg, over), methods=("ties",), robot_ids=res.summary["robots"],
                             cache_dir=args.out / "cache" / f"{slug}-{tag}")
            write_json(args.out / f"{slug}-{tag}.json", r_abl.summary)
            abl[tag] = r_abl.summary["methods"]["ties"]["mse"]
        row = {"dataset": name, "robots": len(res.summary["robots"]), "frames": res.summary["n_frames"],
               "density": res.summary["density_mean"], "vanilla": m["vanilla"]["mse"], "ties": m["ties"]["mse"],
               **{tag: abl.get(tag) for tag in ABLATIONS},
               "vanilla_unseen": m["vanilla"]["mse_unseen"], "ties_unseen": m["ties"]["mse_unseen"],
               "recall": m["ties"]["hidden_recall"], "precision": m["ties"]["hidden_precision"],
               "n_virtual": m["ties"]["n_virtual_mean"], "calib": res.summary["model"]["calibration"]}
        rows.append(row)
        print(json.dumps(row), flush=True)
    write_json(args.out / "mse.json", {"seed": cfg.seed, "robots": robots, "max_frames": frames,
                                       "hypotheses": hyp, "rows": rows})
    lines = ["| dataset | robots / frames | density (/m²) | MSE vanilla | MSE ties | ties/vanilla | "
             "no ties/vanilla | tie product only/vanilla | MSE unseen vanilla | MSE unseen ties | hidden recall | "
             "hidden precision | virtual / hyp. |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    ratio = lambda a, b: "–" if a is None else f"{a / b:.3f}"  # noqa: E731
    for r in rows:
        prec = "–" if r["precision"] is None else f"{r['precision']:.2f}"
        lines.append(f"| {r['dataset']} | {r['robots']} / {r['frames']} | {r['density']:.2f} | {r['vanilla']:.4f} | "
                     f"{r['ties']:.4f} | {r['ties'] / r['vanilla']:.3f} | {ratio(r['no_ties'], r['vanilla'])} | "
                     f"{ratio(r['ties_only'], r['vanilla'])} | "
                     f"{r['vanilla_unseen']:.4f} | "
                     f"{r['ties_unseen']:.4f} | {r['recall']:.2f} | {prec} | {r['n_virtual']:.1f} |")
    (args.out / "mse.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
