"""Paper Fig. p-ties: distributions p(delta | tau, H) of strong and absent social ties.

For HERMES corridor uni-directional (uo-180-180-180), HERMES corridor bi-directional
(bo-360-090-090), SDD hyang video7, ETH seq_eth and UCY Zara01, learn the tie histograms on the
70 % training split (``learn_tie_model``: ties classified over t_c windows, polar bins of 25 cm x
10 deg within r_max = 5 m, in agent i's frame: forward up, left to the left) and draw them as a
grid of polar plots, rows = datasets, columns = strong / absent.

The paper's figure shows HERMES-Bottleneck; the bundled HERMES data has no bottleneck run (only
the Corridor-1D uo-* and Corridor-2D bo-* recordings), so the two corridor runs stand in for it.

    python experiments/fig_ties.py --out results/figures/fig_ties

Writes ``fig_ties.png``, ``fig_ties.csv`` (long form: dataset, tie, r_lo, r_hi, theta_lo,
theta_hi in metres and radians, density per m^2, n = ties behind the histogram) and
``config.json``. Runtime: about 4 s (``--quick``, every 8th frame: about 2 s) on 2 cores.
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
from socialfg.plotting.figures import TIE_KINDS, plot_tie_grid
from socialfg.ties import learn_tie_model, tie_entropies

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402

NAME = "fig_ties"
FIGURE_DATASETS = ["HERMES uo-180-180-180", "HERMES bo-360-090-090", "SDD hyang video7", "ETH seq_eth",
                   "UCY zara01"]
COLUMNS = ["dataset", "tie", "r_lo", "r_hi", "theta_lo", "theta_hi", "density", "n"]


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

    models, entropies, rows = {}, {}, []
    for name in FIGURE_DATASETS:
        # 1. Load and split in time; the histograms come from the training part only.
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        train = training_part(scene.trajectories, cfg.data)
        # 2. Tie histograms p(delta | tau, H) and their normalised entropies.
        model = learn_tie_model(train, cfg=cfg.ties, frame_stride=stride)
        models[name], entropies[name] = model, tie_entropies(model)
        # 3. Long-form rows: one per (tie class, polar bin).
        for kind in TIE_KINDS:
            density, n = getattr(model, kind), (model.n_strong if kind == "strong" else model.n_absent)
            for i in range(len(model.r_edges) - 1):
                for j in range(len(model.theta_edges) - 1):
                    rows.append({"dataset": name, "tie": kind, "r_lo": float(model.r_edges[i]),
                                 "r_hi": float(model.r_edges[i + 1]), "theta_lo": float(model.theta_edges[j]),
                                 "theta_hi": float(model.theta_edges[j + 1]), "density": float(density[i, j]),
                                 "n": n})
        print(f"{name}: {model.n_strong:,} strong ties (H = {entropies[name]['strong']:.3f}), "
              f"{model.n_absent:,} absent (H = {entropies[name]['absent']:.3f})", flush=True)

    # 4. Figure: rows = datasets, columns = strong / absent.
    fig = new_figure(figsize=(9.0, 3.9 * len(models)))
    plot_tie_grid(fig, models, entropies=entropies)
    fig.suptitle("p(δ | τ, H): strong (left) and absent (right) ties, agent frame (forward = up)")
    save_figure(fig, args.out / f"{NAME}.png", dpi=110)
    write_csv(args.out / f"{NAME}.csv", rows, COLUMNS)
    runtime = time.perf_counter() - t_start
    write_json(args.out / "config.json", {"script": NAME, "seed": cfg.seed, "quick": args.quick, "frame_stride": stride,
                                          "datasets": FIGURE_DATASETS, "entropies": entropies,
                                          "runtime_s": round(runtime, 1), "config": to_dict(cfg)})
    print(f"wrote {args.out} in {runtime:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
