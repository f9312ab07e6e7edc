"""README table: does the social model transfer? Leave-one-recording-out within HERMES and across datasets.

For every target recording the same test-split robots, frames and detections are evaluated with
social models learned on different data (issue 11):

* ``own``: the target's own training part (``data.validation_fraction``: the gate on its
  validation part), as ``socialfg evaluate``;
* ``leave-one-out``: pooled over the *other* HERMES runs (:func:`socialfg.learning.learn_pooled_model`,
  ties, calibration and gate from their training / validation parts), for a HERMES target;
* ``ETH+UCY``: pooled over the ETH and UCY recordings, for a HERMES target (and ``HERMES``, pooled
  over all six HERMES runs, for an ETH / UCY target): transfer across datasets;
* ``default``: the model shipped with the package (``socialfg/models/default.npz``), which saw the
  training parts of every bundled recording, the target's included.

A pooled model carries no walkable prior (a map of one place): the target's own, learned from its
training part, is put in, as ``smooth`` builds one from the recording itself.

The noise bound: robots are the unit. With :math:`d_r` the MSE of the method minus that of
``vanilla`` on robot r, the method is *worse than vanilla beyond noise* when the one-sided 95 %
Student lower bound of the mean :math:`d` is above 0 (:mod:`socialfg.evaluation.paired`). ``worse``
in the table marks it.

    python experiments/table_transfer.py [--robots 6] [--max-frames 20] [--hypotheses 5] [--methods vanilla,ties,fg]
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
from socialfg.evaluation.io import write_json
from socialfg.evaluation.paired import paired_verdict
from socialfg.evaluation.runner import evaluate
from socialfg.learning import for_methods, learn_pooled_model, with_scene_walkable
from socialfg.types import SocialModel

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, REPO, add_parallel_args, backend_of  # noqa: E402

HERMES = [n for n in DATASETS if n.startswith("HERMES")]
ETH_UCY = [n for n in DATASETS if n.startswith(("ETH", "UCY"))]


def sources_for(target: str) -> dict[str, list[str]]:
    """The pooled training sets evaluated on ``target`` (name -> recordings)."""
    if target in HERMES:
        return {"leave-one-out": [n for n in HERMES if n != target], "ETH+UCY": ETH_UCY}
    return {"HERMES": HERMES}


def worse_than_vanilla(summary: dict, method: str) -> tuple[float, bool]:
    """(ratio of mean MSEs, whether the per-robot paired difference is > 0 with 95 % confidence)."""
    own, van = [], []
    for r in summary["per_robot"]:
        m = r["methods"]
        if method in m and "vanilla" in m:
            own.append(m[method]["mse"])
            van.append(m["vanilla"]["mse"])
    ratio = summary["methods"][method]["mse"] / summary["methods"]["vanilla"]["mse"]
    return ratio, paired_verdict(own, van) == "worse"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--hypotheses", type=int, default=5)
    ap.add_argument("--methods", default="vanilla,ties,fg")
    ap.add_argument("--targets", default="", help="comma-separated names (default: HERMES, ETH and UCY)")
    ap.add_argument("--no-default", action="store_true", help="skip the shipped default model")
    ap.add_argument("--fg-models", default="own,leave-one-out",
                    help="models evaluated with fg as well (fg is ~5x slower; the others: vanilla and ties)")
    ap.add_argument("--out", type=Path, default=Path("results/transfer"))
    ap.add_argument("--table-only", action="store_true",
                    help="only assemble transfer.md from the per-target rows already in --out (parallel runs)")
    add_parallel_args(ap)
    args = ap.parse_args(argv)
    backend = backend_of(args)
    cfg = load_config(args.config, {"seed": args.seed, "evaluation.max_frames": args.max_frames,
                                    "imputation.hypotheses": args.hypotheses})
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    targets = [t.strip() for t in args.targets.split(",") if t.strip()] or HERMES + ETH_UCY
    scenes = {}

    def scene(name):
        if name not in scenes:
            scenes[name] = load_scene(DATASETS[name], cfg=cfg.data)
        return scenes[name]

    pooled: dict[tuple[str, ...], SocialModel] = {}
    default = None if args.no_default else SocialModel.load(REPO / "socialfg" / "models" / "default.npz")
    rows = []
    fg_models = {t.strip() for t in args.fg_models.split(",")}
    for target in ([] if args.table_only else targets):
        sc = scene(target)
        slug = target.replace(" ", "_")
        t0 = time.time()
        own = evaluate(sc, backend=backend, cfg=cfg, methods=methods if "own" in fg_models else tuple(m for m in methods if m != "fg"),
                       n_robots=args.robots, cache_dir=args.out / "cache" / slug)
        robots = own.summary["robots"]
        results = {"own": own.summary}
        models = {}
        for tag, names in sources_for(target).items():
            key = tuple(names)
            if key not in pooled:
                pooled[key] = learn_pooled_model([scene(n) for n in names], cfg=for_methods(cfg, methods),
                                                 rng=np.random.default_rng(cfg.seed))
            models[tag] = pooled[key]
        if default is not None:
            models["default"] = default
        for tag, model in models.items():
            meths = methods if tag in fg_models else tuple(m for m in methods if m != "fg")
            res = evaluate(sc, backend=backend, cfg=cfg, methods=meths, robot_ids=robots, model=with_scene_walkable(model, sc, cfg=cfg),
                           cache_dir=args.out / "cache" / f"{slug}-{tag}")
            results[tag] = res.summary
        for tag, s in results.items():
            row = {"target": target, "model": tag, "robots": len(s["robots"]), "frames": s["n_frames"],
                   "density": s["density_mean"], "gate": s["model"]["calibration"]["gate_min_density"],
                   "vanilla": s["methods"]["vanilla"]["mse"]}
            for m in methods:
                if m == "vanilla" or m not in s["methods"]:
                    continue
                ratio, worse = worse_than_vanilla(s, m)
                row[m] = {"ratio": ratio, "worse": worse, "recall": s["methods"][m]["hidden_recall"],
                          "precision": s["methods"][m]["hidden_precision"],
                          "virtual": s["methods"][m]["n_virtual_mean"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
        write_json(args.out / f"{slug}.json", {k: {kk: v[kk] for kk in ("robots", "n_frames", "methods", "model",
                                                                         "per_robot")} for k, v in results.items()})
        write_json(args.out / f"rows_{slug}.json", [r for r in rows if r["target"] == target])
        print(f"{target}: {time.time() - t0:.0f} s", flush=True)
    # the table: every target's rows in --out (runs over different --targets may share the folder)
    rows = []
    for name in HERMES + ETH_UCY:
        f = args.out / f"rows_{name.replace(' ', '_')}.json"
        if f.exists():
            rows += json.loads(f.read_text())
    write_json(args.out / "transfer.json", {"seed": cfg.seed, "robots": args.robots, "max_frames": args.max_frames,
                                            "hypotheses": args.hypotheses, "methods": list(methods), "rows": rows})
    others = [m for m in methods if m != "vanilla"]
    head = "| target | social model | robots / frames | gate (/m²) | " + " | ".join(
        f"{m} / vanilla | {m} recall / precision" for m in others) + " |"
    lines = [head, "|" + "---|" * (4 + 2 * len(others))]
    for r in rows:
        gate = "closed" if r["gate"] is None else f"{r['gate']:.3f}"
        cells = []
        for m in others:
            if m not in r:
                cells += ["–", "–"]
                continue
            c = r[m]
            prec = "–" if c["precision"] is None else f"{c['precision']:.2f}"
            cells += [f"{c['ratio']:.3f}{' worse' if c['worse'] else ''}", f"{c['recall']:.2f} / {prec}"]
        lines.append(f"| {r['target']} | {r['model']} | {r['robots']} / {r['frames']} | {gate} | " + " | ".join(cells) + " |")
    (args.out / "transfer.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
