"""Tuning runs that never touch the test part (issue 11): ``ties`` / ``vanilla`` and hidden-person
recall / precision for config overrides, on the validation part or on a nested split.

``--nested`` (default): everything inside the first 70 % of each recording: the table is cut
there (``socialfg.data.nested_tuning_split``; the test part is never read), the model learns on
0-40 %, fits its gate on 40-55 % and robots are scored on 55-70 %, the protocol's validation part;
use it to judge anything the gate itself depends on.
``--no-nested``: the protocol as shipped, robots of the validation part (``evaluation.split =
validation``; the gate was fitted on that part too, with other simulated robots, so it flatters
the gate). One JSON line per recording and override set:

    python experiments/tune_validation.py --datasets "HERMES bo-360-090-090,HERMES uo-180-180-180" \\
        --set imputation.eps_s=0.6 [--set ...] [--robots 6] [--max-frames 20] [--hypotheses 5]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from socialfg.config import load_config
from socialfg.data import load_scene, nested_tuning_split
from socialfg.evaluation.runner import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, add_parallel_args, backend_of  # noqa: E402


def parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def method_row(summary: dict, methods) -> dict:
    """The gate and, per method after ``vanilla``, its MSE ratio to vanilla, hidden recall /
    precision and virtual agents per hypothesis, rounded for a JSON line."""
    m = summary["methods"]
    calib = summary["model"]["calibration"]
    row: dict = {"gate": calib["gate_min_density"]}
    if calib.get("draw_min_q") is not None:  # the model's own draw floor (imputation.fit_draw_min_q)
        row["floor"] = calib["draw_min_q"]
    for meth in methods[1:]:
        prec = m[meth]["hidden_precision"]
        row[meth] = {"ratio": round(m[meth]["mse"] / m["vanilla"]["mse"], 3),
                     "recall": round(m[meth]["hidden_recall"], 3),
                     "precision": None if prec is None else round(prec, 3),
                     "virtual": round(m[meth]["n_virtual_mean"], 1)}
        track = summary.get("tracking", {}).get(meth)
        if track:  # a tracker's method (fg, fg_offline): its IDF1 against everyone in range
            row[meth]["idf1"] = round(track["idf1"], 3)
    return row


def _scene_and_config(path, cfg, nested: bool):
    """The scene and config a run evaluates: as loaded, or cut to the train + validation range with
    the nested fractions. HERMES walls are measured on the protocol's training part (0-55 %), never
    on the test part."""
    scene = load_scene(path, cfg=cfg.data)
    if not nested:
        return scene, cfg
    head, data = nested_tuning_split(scene.trajectories, cfg.data)
    return dataclasses.replace(scene, trajectories=head), dataclasses.replace(cfg, data=data)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--datasets", required=True, help="comma-separated names of experiments/datasets.py")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (repeatable)")
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--hypotheses", type=int, default=5)
    ap.add_argument("--methods", default="vanilla,ties")
    ap.add_argument("--nested", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--config", type=Path, default=None)
    add_parallel_args(ap)
    args = ap.parse_args(argv)
    backend = backend_of(args)
    over = {"evaluation.max_frames": args.max_frames, "imputation.hypotheses": args.hypotheses}
    if not args.nested:
        over["evaluation.split"] = "validation"
    for kv in args.set:
        key, _, val = kv.partition("=")
        over[key] = parse_value(val)
    cfg = load_config(args.config, over)
    methods = tuple(m.strip() for m in args.methods.split(","))
    for name in (n.strip() for n in args.datasets.split(",")):
        t0 = time.time()
        scene, run_cfg = _scene_and_config(DATASETS[name], cfg, args.nested)
        res = evaluate(scene, backend=backend, cfg=run_cfg, n_robots=args.robots, methods=methods)
        row = {"dataset": name, "set": args.set, "nested": args.nested, **method_row(res.summary, methods),
               "s": round(time.time() - t0)}
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
