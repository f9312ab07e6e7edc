r"""Paper Fig. Entropies: normalised entropy of the strong and absent tie distributions per dataset.

For every bundled dataset (``experiments/datasets.py``), learn the tie histograms on the 70 %
training split and compute :math:`\bar H(p) = -\sum p^{r,\theta} \log(p^{r,\theta} / A^{r,\theta})
/ \log A^{R,2\pi}` (paper §Analysis of Tie Patterns, ``socialfg.ties.tie_entropies``): lower means
more structured. Drawn as grouped bars (strong, absent) per dataset.

    python experiments/fig_entropy.py --out results/figures/fig_entropy

Writes ``fig_entropy.png``, ``fig_entropy.csv`` (dataset, n_strong, n_absent, entropy_strong,
entropy_absent) and ``config.json``. Runtime: about 5 s (``--quick``, every 8th frame: about 2 s)
on 2 cores.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from socialfg.config import load_config, to_dict
from socialfg.data import load_scene, training_part
from socialfg.evaluation.io import write_csv, write_json
from socialfg.plotting import new_figure, save_figure
from socialfg.plotting.figures import plot_entropy_bars
from socialfg.ties import learn_tie_model, tie_entropies

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402

NAME = "fig_entropy"
COLUMNS = ["dataset", "n_strong", "n_absent", "entropy_strong", "entropy_absent"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0, help="recorded only: learning the histograms draws nothing")
    ap.add_argument("--frame-stride", type=int, default=1, help="learn from every this many frames")
    ap.add_argument("--out", type=Path, default=Path(f"results/figures/{NAME}"))
    ap.add_argument("--quick", action="store_true", help="every 8th frame")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    cfg = load_config(args.config, {"seed": args.seed})
    stride = 8 if args.quick else args.frame_stride

    rows, entropies = [], {}
    for name, path in DATASETS.items():
        # 1. Load and split in time (the training part).
        scene = load_scene(path, cfg=cfg.data)
        train = training_part(scene.trajectories, cfg.data)
        # 2. Tie histograms on the training split, then their normalised entropies.
        model = learn_tie_model(train, cfg=cfg.ties, frame_stride=stride)
        ent = tie_entropies(model)
        entropies[name] = ent
        rows.append({"dataset": name, "n_strong": model.n_strong, "n_absent": model.n_absent,
                     "entropy_strong": ent["strong"], "entropy_absent": ent["absent"]})
        print(f"{name}: H strong {ent['strong']:.3f} ({model.n_strong:,} ties), "
              f"H absent {ent['absent']:.3f} ({model.n_absent:,})", flush=True)

    # 3. Figure: grouped bars.
    fig = new_figure(figsize=(1.0 + 0.8 * len(rows), 4.5))
    plot_entropy_bars(fig.add_subplot(), entropies,
                      title="normalised entropy of the tie distributions (lower = more structured)")
    save_figure(fig, args.out / f"{NAME}.png", dpi=120)
    write_csv(args.out / f"{NAME}.csv", rows, COLUMNS)
    runtime = time.perf_counter() - t_start
    write_json(args.out / "config.json", {"script": NAME, "seed": cfg.seed, "quick": args.quick, "frame_stride": stride,
                                          "runtime_s": round(runtime, 1), "config": to_dict(cfg)})
    print(f"wrote {args.out} in {runtime:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
