"""Paper Fig. imputation-results: qualitative imputation examples on HERMES.

On HERMES uo-180-180-180 and uo-300-300-300: learn the social model (tie histograms, walkable
prior, calibration) on the 70 % training split, draw ``--robots`` robots among the test-split
pedestrians, replay each robot's perception (LiDAR -> detector -> tracker -> tie classes) over its
evaluation frames, and at the frame with the most hidden people within LiDAR range impute the
occluded crowd (Alg. 1). Each example is one column of four panels: (a) the ground-truth crowd
with the LiDAR rays, visible (blue) and hidden (red) people; (b) the raw detections and the
tracks; (c) q(x); (d) the first imputed crowd (orange) over the ground truth.

"Hidden" = not matched to any believed agent within ``evaluation.match_radius_m`` (Hungarian),
as in the evaluation. The MSEs are those of ``evaluate_robot`` at that frame: vanilla = the
detections' kernel map against the ground truth's, ties = the mean over the H hypotheses of
(detections + virtual agents).

    python experiments/fig_examples.py --out results/figures/fig_examples

Writes ``fig_examples.png``, ``fig_examples.csv`` (one row per example: dataset, robot, frame,
n_gt_in_range, n_detected, n_hidden, n_virtual, MSE vanilla / ties) and ``config.json``.
Runtime: about 45 s (``--quick``: uo-180 only, 2 robots, 10 frames, H = 3, a small
calibration: about 7 s) on 2 cores.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from socialfg.config import load_config, to_dict
from socialfg.data import evaluation_part, load_scene, training_part, validation_part
from socialfg.evaluation.io import write_csv, write_json
from socialfg.evaluation.kde import occupancy_kde
from socialfg.evaluation.metrics import hidden_people, occupancy_mse
from socialfg.evaluation.runner import select_robots
from socialfg.learning import for_methods, learn_model
from socialfg.pipeline import impute_frame, tie_lookup
from socialfg.simulation import eval_frames, robot_frames
from socialfg.plotting import grid_extent, new_figure, save_figure
from socialfg.plotting.figures import ExamplePanels, corridor_window, plot_examples
from socialfg.types import Detections

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402

NAME = "fig_examples"
FIGURE_DATASETS = ["HERMES uo-180-180-180", "HERMES uo-300-300-300"]
COLUMNS = ["dataset", "example", "robot", "frame", "t", "n_gt_in_range", "n_detected", "n_raw_detections",
           "n_hidden", "n_virtual", "n_virtual_mean", "mse_vanilla", "mse_ties", "mse_ties_shown"]
QUICK = {"evaluation.max_frames": 10, "imputation.hypotheses": 3, "imputation.calibration_robots": 2,
         "imputation.calibration_frames": 10}


def above_threshold(det: Detections, threshold: float) -> Detections:
    """The detections the tracker was given (score >= ``threshold``)."""
    keep = det.score >= threshold
    return Detections(det.t, det.pos[keep], det.vel[keep], det.cov[keep], det.score[keep], det.track_id[keep])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=2, help="robots (= examples) per dataset, 2-3")
    ap.add_argument("--out", type=Path, default=Path(f"results/figures/{NAME}"))
    ap.add_argument("--quick", action="store_true", help="uo-180 only, 2 robots, 10 frames, H = 3")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    cfg = load_config(args.config, {"seed": args.seed, **(QUICK if args.quick else {})})
    names = FIGURE_DATASETS[:1] if args.quick else FIGURE_DATASETS
    robots_per = 2 if args.quick else args.robots
    root = np.random.default_rng(cfg.seed)
    sigma = cfg.evaluation.kernel_sigma_m

    examples: list[ExamplePanels] = []
    rows: list[dict] = []
    for name, r_data in zip(names, root.spawn(len(names))):
        r_model, r_robots, r_eval = r_data.spawn(3)
        # 1. Load, split train / validation / test in time, learn the social model (gate on validation).
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        traj = scene.trajectories
        train, test = training_part(traj, cfg.data), evaluation_part(traj, cfg.data)
        model = learn_model(train, scene, cfg=for_methods(cfg, ("ties",)), rng=r_model,
                            validation=validation_part(traj, cfg.data))
        lookup = tie_lookup(model.ties, cfg)
        split_frame = int(test.frame.min())
        # 2. Robots drawn among the test-split pedestrians observed long enough.
        robots = select_robots(test, n=robots_per, ids=None, cfg=cfg, rng=r_robots, source=name)
        for rid, r_robot in zip(robots, r_eval.spawn(len(robots))):
            r_sim, r_imp = r_robot.spawn(2)
            # 3. Replay the robot's perception; keep the frame with the most hidden people in range.
            frames = eval_frames(traj, rid, cfg=cfg, split_frame=split_frame)
            best, best_hidden, best_n = None, None, -1
            for obs in robot_frames(traj, scene.obstacles, rid, cfg=cfg, rng=r_sim, frame_filter=frames):
                hidden = hidden_people(obs.gt_pos, obs.detections.pos, radius_m=cfg.evaluation.match_radius_m)
                in_range = np.linalg.norm(obs.gt_pos - obs.robot_pos, axis=1) <= cfg.sensing.range_max_m
                n_hid = int(np.count_nonzero(hidden & in_range))
                if n_hid > best_n:
                    best, best_hidden, best_n = obs, hidden, n_hid
            if best is None:
                print(f"{name} robot {rid}: no evaluation frame, skipped", flush=True)
                continue
            obs, hidden = best, best_hidden
            # 4. Impute at that frame: communities, q(x), H hypotheses (Alg. 1).
            _, occ, hyps = impute_frame(obs, model, lookup, cfg=cfg, rng=r_imp)
            # 5. Occupancy MSE of that frame, as in evaluate_robot.
            grid, det = obs.blind.grid, obs.detections
            pi = occupancy_kde(obs.gt_pos, grid, sigma_m=sigma)
            pi_hyp = np.stack([occupancy_kde(np.concatenate([det.pos, h.pos]), grid, sigma_m=sigma) for h in hyps])
            in_range = np.linalg.norm(obs.gt_pos - obs.robot_pos, axis=1) <= cfg.sensing.range_max_m
            row = {"dataset": name, "example": len(examples), "robot": rid, "frame": obs.frame, "t": obs.t,
                   "n_gt_in_range": int(in_range.sum()), "n_detected": len(det),
                   "n_raw_detections": len(above_threshold(obs.raw_detections, cfg.detection.score_threshold)),
                   "n_hidden": best_n, "n_virtual": len(hyps[0]),
                   "n_virtual_mean": float(np.mean([len(h) for h in hyps])),
                   "mse_vanilla": occupancy_mse(pi, occupancy_kde(det.pos, grid, sigma_m=sigma)),
                   "mse_ties": occupancy_mse(pi, pi_hyp), "mse_ties_shown": occupancy_mse(pi, pi_hyp[0])}
            rows.append(row)
            print(f"{name} robot {rid} frame {obs.frame}: {row['n_gt_in_range']} people in range, "
                  f"{row['n_detected']} tracked, {best_n} hidden, {row['n_virtual']} imputed; MSE vanilla "
                  f"{row['mse_vanilla']:.4f}, ties {row['mse_ties']:.4f}", flush=True)
            raw_kept = above_threshold(obs.raw_detections, cfg.detection.score_threshold)
            examples.append(ExamplePanels(
                title=f"{name}, robot {rid}, frame {obs.frame}: {row['n_gt_in_range']} people in range, "
                      f"{best_n} hidden", scan=obs.scan, blind=obs.blind,
                gt_pos=obs.gt_pos, gt_hidden=hidden, raw=raw_kept, tracks=det, occupancy=occ, hypothesis=hyps[0],
                obstacles=scene.obstacles, robot_pos=obs.robot_pos, robot_heading=obs.robot_heading,
                window=corridor_window(scene.obstacles, grid)))

    # 6. Figure: one column per example, rows (a)-(d).
    if not examples:
        print(f"{NAME}: no robot had an evaluation frame; nothing drawn", file=sys.stderr)
        return 1
    windows = [ex.window or grid_extent(ex.occupancy.grid) for ex in examples]
    aspect = max((y1 - y0) / (x1 - x0) for x0, x1, y0, y1 in windows)
    # Inches per example column; a row is as tall as the tallest window needs on an axes about
    # 0.8 in narrower than the column (y labels, colour bar), plus its title and x labels.
    col_w = 6.0
    row_h = (col_w - 0.8) * aspect + 0.9
    fig = new_figure(figsize=(col_w * len(examples), 4 * row_h + 0.5))
    plot_examples(fig, examples)
    save_figure(fig, args.out / f"{NAME}.png", dpi=110)
    write_csv(args.out / f"{NAME}.csv", rows, COLUMNS)
    runtime = time.perf_counter() - t_start
    write_json(args.out / "config.json", {"script": NAME, "seed": cfg.seed, "quick": args.quick, "datasets": names,
                                          "robots_per_dataset": robots_per, "runtime_s": round(runtime, 1),
                                          "config": to_dict(cfg)})
    print(f"wrote {args.out} in {runtime:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
