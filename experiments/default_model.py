"""The social model shipped with socialfg (``socialfg/models/default.npz``), used by
``socialfg smooth --bag`` when no ``--ties`` model is given.

Learned with :func:`socialfg.learning.learn_pooled_model` from every bundled recording
(experiments/datasets.py): tie samples of their training parts (first 55 %) pooled, calibration
fitted on simulated robots of those training parts, the imputation gate on simulated robots of
their validation parts (55-70 %), no walkable prior (a map of one scene). The test parts (last 30 %)
are never seen.
Its provenance (datasets, split, config hash, code version) is saved inside the file.
Runtime: about 10 minutes on 2 cores.

    python experiments/default_model.py [--out socialfg/models/default.npz] [--config FILE] [--seed N]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, REPO  # noqa: E402

from socialfg.config import load_config  # noqa: E402
from socialfg.data import load_scene  # noqa: E402
from socialfg.learning import learn_pooled_model  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "socialfg" / "models" / "default.npz")
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--datasets", default="", help="comma-separated names of experiments/datasets.py (default: all)")
    args = ap.parse_args(argv)
    cfg = load_config(args.config, {"seed": args.seed} if args.seed is not None else None)
    names = [n.strip() for n in args.datasets.split(",") if n.strip()] or list(DATASETS)
    # 1. every bundled recording
    scenes = [load_scene(DATASETS[n], cfg=cfg.data) for n in names]
    # 2. pooled ties, calibration and gate from their training splits
    model = learn_pooled_model(scenes, cfg=cfg, rng=np.random.default_rng(cfg.seed))
    # 3. save with provenance
    model.save(args.out)
    c = model.calibration
    print(f"wrote {args.out}: {model.ties.n_strong} strong / {model.ties.n_absent} absent ties from "
          f"{len(scenes)} recordings; q = sigmoid({c.a:.3f} L + {c.b:.3f} + context {list(np.round(c.context, 3))}), "
          f"gate {c.gate_min_density:.3f} /m^2")
    return 0


if __name__ == "__main__":
    sys.exit(main())
