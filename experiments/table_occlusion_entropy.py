"""README tables: occlusion severity (paper Fig. occlusion-severity) and tie entropies (Fig. Entropies).

For every bundled dataset: replace robots one at a time (seeded draw), classify every in-range
person by the fraction of its rays that are occluded, and learn the strong/absent tie histograms
on the training split and report their normalised entropies. Runtime: about 2-4 minutes.

    python experiments/table_occlusion_entropy.py --out results/occlusion_entropy
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from socialfg.config import load_config
from socialfg.data import load_scene, training_part
from socialfg.evaluation.io import write_json
from socialfg.data import eligible_agents as eligible_robots
from socialfg.sensing import occlusion_classes, scene_occlusion
from socialfg.ties import learn_tie_model, tie_entropies

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--frame-stride", type=int, default=4)
    ap.add_argument("--out", type=Path, default=Path("results/occlusion_entropy"))
    ap.add_argument("--quick", action="store_true", help="3 robots, stride 8")
    args = ap.parse_args(argv)
    cfg = load_config(args.config, {"seed": args.seed})
    robots, stride = (3, 8) if args.quick else (args.robots, args.frame_stride)
    rows = []
    for name, path in DATASETS.items():
        # 1. Load and split.
        scene = load_scene(path, cfg=cfg.data)
        train = training_part(scene.trajectories, cfg.data)
        # 2. Occlusion severity over robots drawn among everybody observed long enough.
        rng = np.random.default_rng(cfg.seed)
        elig = eligible_robots(scene.trajectories, min_duration_s=cfg.evaluation.min_robot_duration_s)
        ids = [int(i) for i in rng.choice(elig, size=min(robots, len(elig)), replace=False)]
        occ = scene_occlusion(scene.trajectories, scene.obstacles, ids, cfg=cfg.sensing, frame_stride=stride)
        classes = occlusion_classes(occ)
        # 3. Tie histograms on the training split and their entropies.
        model = learn_tie_model(train, cfg=cfg.ties)
        ent = tie_entropies(model)
        row = {"dataset": name, "n_person_frames": int(len(occ)), **classes,
               "n_strong": model.n_strong, "n_absent": model.n_absent,
               "entropy_strong": ent["strong"], "entropy_absent": ent["absent"]}
        rows.append(row)
        print(json.dumps(row))
    write_json(args.out / "occlusion_entropy.json", {"seed": cfg.seed, "robots": robots, "frame_stride": stride,
                                                     "rows": rows})
    lines = ["| dataset | fully visible | partially occl. | largely occl. | fully occl. | strong ties | "
             "absent ties | H̄ strong | H̄ absent |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['dataset']} | {r['fully_visible']:.1%} | {r['partially_occluded']:.1%} | "
                     f"{r['largely_occluded']:.1%} | {r['fully_occluded']:.1%} | {r['n_strong']:,} | "
                     f"{r['n_absent']:,} | {r['entropy_strong']:.3f} | {r['entropy_absent']:.3f} |")
    (args.out / "occlusion_entropy.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
