"""README tables: LiDAR person detection (AP, peak F1) and Vanilla-MOT tracking (MOTA, MOTP, IDF1).

For every bundled dataset and both scan-based detectors (``geometric``, ``learned``), robots are
drawn from the test split (seeded) and run with range noise 0.01 m and dropouts 1 % (as in
training); detections are scored against the people visible in each scan (hit by >= 3 rays),
tracks against all people within the 8 m range (``tracking``) and the visible ones
(``tracking_visible``). Runtime: about 10 minutes for all datasets on 2 cores.

    python experiments/table_perception.py --out results/perception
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
from datasets import DATASETS, add_parallel_args, backend_of  # noqa: E402

DETECTORS = ("geometric", "learned")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--max-frames", type=int, default=40)
    ap.add_argument("--datasets", type=str, default=None, help="comma-separated names (default: all bundled)")
    ap.add_argument("--out", type=Path, default=Path("results/perception"))
    ap.add_argument("--quick", action="store_true", help="2 robots, 8 frames")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. evaluation.split=validation (repeatable; for tuning runs)")
    ap.add_argument("--detectors", type=str, default=",".join(DETECTORS))
    add_parallel_args(ap)
    args = ap.parse_args(argv)
    backend = backend_of(args)
    extra = {}
    for kv in args.set:
        k, _, v = kv.partition("=")
        try:
            extra[k] = json.loads(v)
        except json.JSONDecodeError:
            extra[k] = v
    robots, frames = (2, 8) if args.quick else (args.robots, args.max_frames)
    names = args.datasets.split(",") if args.datasets else list(DATASETS)
    rows = []
    for name in names:
        scene = load_scene(DATASETS[name])
        slug = name.replace(" ", "_")
        for det in (d for d in args.detectors.split(",") if d):
            # 1. Same robots for both detectors (same seed); noise and dropouts on, as in training.
            cfg = load_config(args.config, {"seed": args.seed, "evaluation.max_frames": frames,
                                            "detection.detector": det, "sensing.range_noise_std_m": 0.01,
                                            "sensing.dropout_prob": 0.01, **extra})
            res = evaluate(scene, backend=backend, cfg=cfg, methods=("vanilla",), n_robots=robots,
                           cache_dir=args.out / "cache" / f"{slug}-{det}")
            s = res.summary
            write_json(args.out / f"{slug}-{det}.json", s)
            row = {"dataset": name, "detector": det, **{k: v for k, v in s["detection"].items() if k != "detector"},
                   **{f"mot_{k}": v for k, v in s["tracking"]["vanilla"].items()},
                   **{f"motvis_{k}": v for k, v in s["tracking_visible"]["vanilla"].items()},
                   "detect_ms": s["timing_ms"].get("detection", 0.0), "frames": s["n_frames"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    write_json(args.out / "perception.json", {"seed": args.seed, "robots": robots, "max_frames": frames, "rows": rows})
    lines = ["| dataset | detector | AP@0.3 | AP@0.5 | peak F1 | MOTA (in range) | MOTP [m] | IDF1 | ID sw. | "
             "MOTA (visible) | IDF1 (visible) | detector ms |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['dataset']} | {r['detector']} | {r['ap_0.3']:.3f} | {r['ap_0.5']:.3f} | {r['peak_f1']:.3f} | "
                     f"{r['mot_mota']:.3f} | {r['mot_motp']:.3f} | {r['mot_idf1']:.3f} | {r['mot_id_switches']} | "
                     f"{r['motvis_mota']:.3f} | {r['motvis_idf1']:.3f} | {r['detect_ms']:.1f} |")
    (args.out / "perception.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
