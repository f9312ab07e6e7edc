"""Where can hidden people be placed? A probe of q's features on the nested split of one recording
(docs/choices.md, "Shadow features"): never reads the test part.

Unseen cells of simulated robots in 0-40 % of the recording (q's training part in the nested
split) are fitted; robots of 55-70 % are scored. Per cell: the label is a hidden person (missed by
Vanilla-MOT's tracks) within 0.5 m; printed are the base rate, AUC and the precision of the top
cells for the logistic calibration on the base context features and on every shadow feature
(and, when scikit-learn is installed, a gradient-boosted classifier on the same columns). Then
Algorithm 1 (disk target, the shipped draw, H 5) runs on the scored robots with each
calibration: hidden-person recall / precision as the evaluation counts them, and the occupancy
MSE against Vanilla-MOT's tracks alone with the gate off (what the gate would weigh).

    python experiments/probe_shadow.py --dataset "HERMES bo-360-090-090" --robots 10 --frames 40
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from socialfg.config import load_config
from socialfg.data import eligible_agents, evaluation_part, load_scene, nested_tuning_split, training_part
from socialfg.evaluation.kde import occupancy_kde
from socialfg.evaluation.metrics import hidden_match_counts, hidden_people, occupancy_mse
from socialfg.imputation import calibration_samples, fit_calibration
from socialfg.imputation.occupancy import BASE_CONTEXT_FEATURES, q_support
from socialfg.imputation.sampling import impute
from socialfg.imputation.shadow import DEPTH_EDGES_M, SHADOW_FEATURES
from socialfg.imputation.walkable import walkable_on_grid
from socialfg.learning.model import _scene_walkable
from socialfg.pipeline.frame import tie_lookup
from socialfg.simulation import eval_frames
from socialfg.simulation.robot import robot_frames
from socialfg.ties import build_communities, learn_tie_model

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS  # noqa: E402

N_BASE = 1 + len(BASE_CONTEXT_FEATURES)  # the tie product and the base context


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney, ties averaged)."""
    from scipy.stats import rankdata

    r = rankdata(score)
    pos = label.astype(bool)
    n1, n0 = pos.sum(), (~pos).sum()
    return float((r[pos].sum() - n1 * (n1 + 1) / 2) / max(n1 * n0, 1))


def top_precision(score: np.ndarray, label: np.ndarray, share: float) -> float:
    k = max(1, int(share * len(score)))
    return float(label[np.argsort(-score, kind="stable")[:k]].mean())


def robot_observations(traj, part, scene, cfg, rng, n_robots, n_frames, split_frame=None, end_frame=None):
    elig = eligible_agents(part, min_duration_s=cfg.evaluation.min_robot_duration_s)
    for rid in rng.choice(elig, size=min(n_robots, len(elig)), replace=False):
        frames = eval_frames(traj, int(rid), cfg=cfg, split_frame=split_frame, end_frame=end_frame)[:n_frames]
        if len(frames):
            yield from robot_frames(traj, scene.obstacles, int(rid), cfg=cfg, rng=rng, frame_filter=frames)


def frame_samples(obs, lookup, walk, cfg):
    """(communities, walkable mask, features (n, 1 + 32), disk labels) of one frame's unseen cells."""
    wmask = walkable_on_grid(walk, obs.blind.grid) if walk is not None else None
    det = obs.detections
    comm = build_communities(det.pos, det.vel, obs.strong, obs.blind.grid, cfg=cfg.communities,
                             cells=q_support(obs.blind, wmask, cfg.imputation))
    hidden = hidden_people(obs.gt_pos, det.pos, radius_m=cfg.evaluation.match_radius_m)
    f, y = calibration_samples(det, comm, obs.blind, lookup, obs.gt_pos[hidden], robot_pos=obs.robot_pos,
                               cfg=dataclasses.replace(cfg.imputation, shadow_features="all"), walkable=wmask,
                               label_radius_m=cfg.evaluation.match_radius_m, max_samples=10**9, target="disk",
                               context=True)
    return comm, wmask, f, y.astype(bool), obs.gt_pos[hidden]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="HERMES bo-360-090-090")
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--hypotheses", type=int, default=5)
    args = ap.parse_args(argv)
    cfg = load_config(None)
    scene = load_scene(DATASETS[args.dataset], cfg=cfg.data)
    head, dcfg = nested_tuning_split(scene.trajectories, cfg.data)
    cfg = dataclasses.replace(cfg, data=dcfg, evaluation=dataclasses.replace(cfg.evaluation, max_frames=0))
    scene = dataclasses.replace(scene, trajectories=head)
    train = training_part(head, cfg.data)
    scored = evaluation_part(head, cfg.data, "test")  # 55-70 % of the recording
    ties = learn_tie_model(train, cfg=cfg.ties)
    walk = _scene_walkable(train, scene, cfg)
    lookup = tie_lookup(ties, cfg)
    r_fit, r_score = np.random.default_rng(cfg.seed).spawn(2)
    feats, labels = [], []
    for obs in robot_observations(train, train, scene, cfg, r_fit, args.robots, args.frames):
        _, _, f, y, _ = frame_samples(obs, lookup, walk, cfg)
        feats.append(f)
        labels.append(y)
    x_fit, y_fit = np.concatenate(feats), np.concatenate(labels)
    cals = {"base features": fit_calibration(x_fit[:, :N_BASE], y_fit, label_radius_m=0.5),
            "shadow features": fit_calibration(x_fit, y_fit, label_radius_m=0.5)}
    print(f"fitted on {len(y_fit)} cells (base rate {y_fit.mean():.3f}); tie slope: base "
          f"{cals['base features'].a:.3f}, shadow {cals['shadow features'].a:.3f}")
    gbm = None
    try:
        from sklearn.ensemble import HistGradientBoostingClassifier

        gbm = HistGradientBoostingClassifier(max_iter=300, learning_rate=0.05, l2_regularization=1.0,
                                             random_state=0).fit(x_fit, y_fit)
    except ImportError:
        print("(scikit-learn not installed: no gradient-boosted row)")
    icfg = dataclasses.replace(cfg.imputation, hypotheses=args.hypotheses)
    counts = {name: np.zeros(3) for name in cals}
    mse = {name: np.zeros(2) for name in cals}  # summed over frames: detections alone, with the hypotheses
    sigma = cfg.evaluation.kernel_sigma_m
    cells_x, cells_y = [], []
    frames = robot_observations(head, scored, scene, cfg, r_score, args.robots, args.frames,
                                split_frame=int(scored.frame.min()), end_frame=int(scored.frame.max()) + 1)
    for obs in frames:
        comm, wmask, f, y, hidden_pos = frame_samples(obs, lookup, walk, cfg)
        cells_x.append(f)
        cells_y.append(y)
        truth = occupancy_kde(obs.gt_pos, obs.blind.grid, sigma_m=sigma)
        alone = occupancy_mse(truth, occupancy_kde(obs.detections.pos, obs.blind.grid, sigma_m=sigma))
        for name, cal in cals.items():
            _, hyps = impute(obs.detections, comm, obs.blind, lookup, cal, robot_pos=obs.robot_pos,
                             robot_heading=obs.robot_heading, cfg=icfg, walkable=wmask,
                             rng=np.random.default_rng(1), gate=False)
            with_h = np.mean([occupancy_mse(truth, occupancy_kde(np.concatenate([obs.detections.pos, h.pos]),
                                                                  obs.blind.grid, sigma_m=sigma)) for h in hyps])
            mse[name] += (alone, with_h)
            for hyp in hyps:
                counts[name] += hidden_match_counts(hidden_pos, hyp.pos, robot_pos=obs.robot_pos,
                                                    r_nav_m=icfg.r_nav_m, radius_m=cfg.evaluation.match_radius_m)
    x_s, y_s = np.concatenate(cells_x), np.concatenate(cells_y)
    print(f"scored {len(y_s)} cells, base rate {y_s.mean():.3f}")
    for j, name in enumerate(SHADOW_FEATURES[: 2 * (len(DEPTH_EDGES_M) + 1) + 1]):  # the one-hot rows
        on = x_s[:, N_BASE + j] > 0
        if on.any():
            print(f"cells {name:30s} share {on.mean():.3f}  hidden within 0.5 m {y_s[on].mean():.3f}")
    scores = {name: x_s[:, : 1 + len(cal.context)] @ np.r_[cal.a, cal.context] + cal.b for name, cal in cals.items()}
    if gbm is not None:
        scores["gradient-boosted, shadow features"] = gbm.predict_proba(x_s)[:, 1]
    for name, s in scores.items():
        tops = "  ".join(f"top {int(100 * k)} % {top_precision(s, y_s, k):.2f}" for k in (0.02, 0.05, 0.1, 0.2))
        print(f"per cell, {name:34s} AUC {auc(s, y_s):.3f}  {tops}")
    for name, (m, h, v) in counts.items():
        print(f"Alg. 1, {name:16s} hidden recall {m / max(h, 1):.3f}  precision {m / max(v, 1):.3f}  "
              f"virtual per hypothesis-frame {v / max(len(cells_y) * args.hypotheses, 1):.1f}  "
              f"MSE / vanilla (no gate) {mse[name][1] / max(mse[name][0], 1e-12):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
