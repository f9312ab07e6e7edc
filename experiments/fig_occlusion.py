"""Paper Fig. occlusion-severity: how occluded people are, per dataset, for a robot inside the crowd.

For each recording (HERMES uni-directional uo-* and bi-directional bo-* runs, ETH seq_eth and
seq_hotel, UCY Zara01/02, and SDD hyang video7 unless ``--no-sdd``) robots replace pedestrians one
at a time (the seeded draw of ``experiments/table_occlusion_entropy.py``, so the numbers agree with
its table), every in-range person is classified by the fraction of its rays that are occluded
(Fully-Visible < 15 % <= Partially < 50 % <= Largely < 85 % <= Fully-Occluded), and the class
fractions are drawn as stacked bars, one panel per family as in the paper (ETH / Zara / HERMES
uni / HERMES bi, plus SDD). A pooled bar per family weighs each recording by its person-frames.

    python experiments/fig_occlusion.py --out results/figures/fig_occlusion

Writes ``fig_occlusion.png``, ``fig_occlusion.csv`` (group, dataset, the four class fractions, n =
person-frames) and ``config.json``. Runtime: about 3 s (``--quick``: about 2 s) on 2 cores.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from socialfg.config import load_config, to_dict
from socialfg.data import load_scene
from socialfg.evaluation.io import write_csv, write_json
from socialfg.data import eligible_agents as eligible_robots
from socialfg.plotting import OCCLUSION_CLASSES, new_figure, save_figure
from socialfg.plotting.figures import plot_occlusion_groups
from socialfg.sensing import occlusion_classes, scene_occlusion

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402

NAME = "fig_occlusion"
# Panels of the paper's figure, in its order; SDD is an extra panel.
GROUPS: dict[str, list[str]] = {
    "ETH": ["ETH seq_eth", "ETH seq_hotel"],
    "Zara": ["UCY zara01", "UCY zara02"],
    "HERMES uni-directional": [n for n in DATASETS if n.startswith("HERMES uo-")],
    "HERMES bi-directional": [n for n in DATASETS if n.startswith("HERMES bo-")],
    "SDD": ["SDD hyang video7"],
}
POOLED = "pooled"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=10, help="robots per dataset")
    ap.add_argument("--frame-stride", type=int, default=4, help="scan every this many frames of a robot path")
    ap.add_argument("--no-sdd", action="store_true", help="leave out the SDD panel")
    ap.add_argument("--out", type=Path, default=Path(f"results/figures/{NAME}"))
    ap.add_argument("--quick", action="store_true", help="3 robots, stride 8")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    cfg = load_config(args.config, {"seed": args.seed})
    robots, stride = (3, 8) if args.quick else (args.robots, args.frame_stride)
    groups = {g: names for g, names in GROUPS.items() if not (args.no_sdd and g == "SDD")}

    rows: list[dict] = []
    fractions: dict[str, dict[str, dict[str, float]]] = {}
    counts: dict[str, dict[str, int]] = {}
    for group, names in groups.items():
        fractions[group], counts[group] = {}, {}
        pooled: list[np.ndarray] = []
        for name in names:
            # 1. Load the recording (whole table: severity needs no training split).
            scene = load_scene(DATASETS[name], cfg=cfg.data)
            # 2. Robots: a seeded draw among everybody observed long enough (as table_occlusion_entropy).
            rng = np.random.default_rng(cfg.seed)
            elig = eligible_robots(scene.trajectories, min_duration_s=cfg.evaluation.min_robot_duration_s)
            ids = [int(i) for i in rng.choice(elig, size=min(robots, len(elig)), replace=False)]
            # 3. Occluded ray fraction of every in-range person, over the robots' noise-free scans.
            occ = scene_occlusion(scene.trajectories, scene.obstacles, ids, cfg=cfg.sensing, frame_stride=stride)
            # 4. The paper's four classes.
            classes = occlusion_classes(occ)
            fractions[group][name] = classes
            counts[group][name] = int(len(occ))
            pooled.append(occ)
            rows.append({"group": group, "dataset": name, **classes, "n": len(occ), "robots": len(ids)})
            print(f"{name}: " + ", ".join(f"{k} {v:.1%}" for k, v in classes.items()) + f" (n = {len(occ)})",
                  flush=True)
        # 5. Pooled over the family (each person-frame counts once).
        if len(names) > 1:
            occ_all = np.concatenate(pooled)
            fractions[group][POOLED] = occlusion_classes(occ_all)
            counts[group][POOLED] = int(len(occ_all))
            rows.append({"group": group, "dataset": POOLED, **fractions[group][POOLED], "n": len(occ_all),
                         "robots": sum(r["robots"] for r in rows if r["group"] == group)})

    # 6. Figure: one panel per family.
    widths = sum(len(v) for v in fractions.values())
    fig = new_figure(figsize=(2.0 + 1.1 * widths, 4.8))
    plot_occlusion_groups(fig, fractions, counts=counts,
                          title=f"occlusion severity ({robots} robots per dataset, every {stride}th frame)")
    save_figure(fig, args.out / f"{NAME}.png", dpi=120)
    write_csv(args.out / f"{NAME}.csv", rows, ["group", "dataset", *OCCLUSION_CLASSES, "n", "robots"])
    runtime = time.perf_counter() - t_start
    write_json(args.out / "config.json", {"script": NAME, "seed": cfg.seed, "quick": args.quick, "robots": robots,
                                          "frame_stride": stride, "runtime_s": round(runtime, 1),
                                          "config": to_dict(cfg)})
    print(f"wrote {args.out} in {runtime:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
