"""Tuning run for pooled models (issue 11): leave-one-recording-out within HERMES, scored on the
target's *validation* robots (never its test part), with a config override such as
``imputation.gate_per_source=true``. One JSON line per target:

    python experiments/tune_pooled_gate.py --targets "HERMES bo-360-050-050" [--set KEY=VALUE ...]
        [--robots 6] [--max-frames 20] [--hypotheses 5]

The pool (the other HERMES runs) learns ties and calibration on their training parts and fits its
gate on their validation parts; the target brings its own walkable prior from its training part.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from socialfg.config import load_config
from socialfg.data import load_scene
from socialfg.evaluation.runner import evaluate
from socialfg.learning import for_methods, learn_pooled_model
from socialfg.learning.model import with_scene_walkable

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, add_parallel_args, backend_of  # noqa: E402
from tune_validation import method_row, parse_value  # noqa: E402

HERMES = [n for n in DATASETS if n.startswith("HERMES")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--targets", required=True, help="comma-separated HERMES names of experiments/datasets.py")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (repeatable)")
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--hypotheses", type=int, default=5)
    ap.add_argument("--methods", default="vanilla,ties")
    add_parallel_args(ap)
    args = ap.parse_args(argv)
    backend = backend_of(args)
    over = {"evaluation.max_frames": args.max_frames, "imputation.hypotheses": args.hypotheses,
            "evaluation.split": "validation"}
    for kv in args.set:
        key, _, val = kv.partition("=")
        over[key] = parse_value(val)
    cfg = load_config(None, over)
    methods = tuple(m.strip() for m in args.methods.split(","))
    for target in (t.strip() for t in args.targets.split(",")):
        t0 = time.time()
        others = [n for n in HERMES if n != target]
        pooled = learn_pooled_model([load_scene(DATASETS[n], cfg=cfg.data) for n in others],
                                    cfg=for_methods(cfg, methods),
                                    rng=np.random.default_rng(cfg.seed))
        sc = load_scene(DATASETS[target], cfg=cfg.data)
        res = evaluate(sc, backend=backend, cfg=cfg, methods=methods, n_robots=args.robots,
                       model=with_scene_walkable(pooled, sc, cfg=cfg))
        row = {"target": target, "set": args.set, **method_row(res.summary, methods), "s": round(time.time() - t0)}
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
