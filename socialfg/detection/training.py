"""Training data and training loop of the ``learned`` detector (``socialfg train-detector``).

Scans are simulated by our own sensing module along robot paths in the *training* split of each
scene (a random eligible pedestrian replaced by the robot, :func:`socialfg.sensing.scan_frames`,
the sensing chain the simulated robots of the evaluation use too),
with range noise and dropouts on. Point labels come from the simulator's ground truth
(``Scan.hit_agent``): offline training on the training split only, never at detection time.
torch is imported inside the functions (and through :mod:`socialfg.detection.learned`).
"""
from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from socialfg.atomic import atomic_path
from socialfg.config import Config
from socialfg.data import eligible_agents, training_part
from socialfg.detection.cutouts import point_xy, scan_cutouts, to_polar_frame
from socialfg.errors import InputError
from socialfg.sensing import scan_frames
from socialfg.sensing.robot import lagged_path, robot_path
from socialfg.types import Scene

log = logging.getLogger(__name__)

Progress = Callable[[str, int], Callable[[int], None]]
VAL_FRACTION = 0.1  # scans held out for validation
REG_WEIGHT = 1.0  # weight of the offset loss against the classification loss
SMOOTH_L1_BETA_M = 0.1  # metres: quadratic below, linear above
MAX_ROBOTS_PER_SCENE = 40  # robots sampled per scene (more robots = more diverse crowds)


def _no_progress(stage: str, total: int) -> Callable[[int], None]:
    return lambda n=1: None


def scan_labels(scan, gt_id: NDArray, gt_pos: NDArray, idx: NDArray, *,
                min_visible_rays: int) -> tuple[NDArray, NDArray, NDArray]:
    """Ground-truth label, ignore mask and centre offset of the points ``idx`` of one scan.

    A point is a person point when its ray hit a person hit by at least ``min_visible_rays`` rays;
    a point on a person seen by fewer rays is *ignored* (neither person nor background: the
    evaluation does not count such people either). The offset is the person's centre minus the
    point, in the point's polar frame (along the ray, across it), metres; zero for background.

    Args:
        scan: a simulated scan (reads ``hit_agent``: training only).
        gt_id: (P,) int64 ids of the people present; gt_pos: (P, 2) float64 m world.
        idx: (N,) int64 rays with a return.
        min_visible_rays: visibility threshold.
    Returns:
        label (N,) bool, ignore (N,) bool, offset (N, 2) float32.
    """
    hit = scan.hit_agent[idx]
    ids, counts = np.unique(scan.hit_agent[scan.hit_agent >= 0], return_counts=True)
    visible = ids[counts >= min_visible_rays]
    label = np.isin(hit, visible)
    ignore = (hit >= 0) & ~label
    offset = np.zeros((len(idx), 2), dtype=np.float32)
    if label.any():
        order = np.argsort(gt_id)
        rows = order[np.searchsorted(gt_id[order], hit[label])]
        x, y, th = scan.pose
        d = gt_pos[rows] - np.array([x, y])
        c, s = np.cos(th), np.sin(th)
        centre = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])  # robot frame
        pt = point_xy(scan.angles, scan.ranges, idx[label])
        offset[label] = to_polar_frame(centre - pt, scan.angles[idx[label]]).astype(np.float32)
    return label, ignore, offset


def inside_a_body(sf) -> bool:
    """Whether the sensor of a :class:`~socialfg.sensing.replay.ScanFrame` lies within 0.1 m of a
    leg or body circle (a follower's scan from inside somebody is not a scan anyone records)."""
    if len(sf.circles) == 0:
        return False
    d = np.linalg.norm(sf.circles[:, :2] - sf.scan.pose[:2], axis=1)
    return bool(np.any(d < sf.circles[:, 2] + 0.1))


def generate_training_data(
    scenes: Sequence[Scene], *, cfg: Config, n_scans: int, rng: np.random.Generator,
    progress: Progress | None = None, temporal: bool = False,
) -> tuple[NDArray, NDArray, NDArray, dict[str, Any]]:
    """Cutouts, labels and offsets from simulated scans of the training splits.

    Per scene (``n_scans`` spread evenly over the scenes): the training split
    (:func:`~socialfg.data.training_part`), up to ``MAX_ROBOTS_PER_SCENE`` random
    eligible pedestrians (observed >= ``cfg.evaluation.min_robot_duration_s``) replaced in turn
    by the robot, every k-th frame of each path (k chosen so the scene yields its share, random
    start), sensing noise ``train_noise_std_m`` and dropouts ``train_dropout_prob`` on. Points on
    people seen by fewer than ``min_visible_rays`` rays are left out (see :func:`scan_labels`).

    Args:
        scenes: loaded scenes (full tables; only their training split is used).
        cfg: configuration (data split, sensing, detection cutout and train settings).
        n_scans: total number of scans.
        rng: randomness (robot choice, frame phase, sensor noise).
        progress: optional ``progress(stage, total) -> advance(n)``.
        temporal: two-channel cutouts (:func:`~socialfg.detection.cutouts.temporal_cutouts`): each
            scan with the one of its path's previous frame, aligned by the robot's poses.
    Returns:
        cut: (N, cutout_points) float32 (temporal: (N, 2, cutout_points)); label: (N,) bool; offset: (N, 2) float32 metres;
        meta: ``scan_index`` (N,) int64 (scan of each point), ``scene`` (S,) scene index of each
        scan, ``scene_names``, ``n_ignored``.
    Raises:
        InputError: no scene, or a scene without an eligible robot in its training split.
    """
    if not scenes:
        raise InputError("generate_training_data: no scenes given")
    advance = (progress or _no_progress)("training scans", int(n_scans))
    det = cfg.detection
    sim_cfg = dataclasses.replace(cfg, sensing=dataclasses.replace(
        cfg.sensing, range_noise_std_m=det.train_noise_std_m, dropout_prob=det.train_dropout_prob))
    share = np.full(len(scenes), n_scans // len(scenes))
    share[: n_scans % len(scenes)] += 1
    cuts, labels, offsets, scan_index, scan_scene = [], [], [], [], []
    n_ignored = 0
    for s_i, (scene, n_s, s_rng) in enumerate(zip(scenes, share, rng.spawn(len(scenes)))):
        if n_s == 0:
            continue
        train = training_part(scene.trajectories, cfg.data)
        elig = eligible_agents(train, min_duration_s=cfg.evaluation.min_robot_duration_s)
        if len(elig) == 0:
            raise InputError(f"{scene.name}: no eligible robot in the training split")
        robots = s_rng.permutation(elig)[:MAX_ROBOTS_PER_SCENE]
        paths = [train.frame[train.agent_id == r] for r in robots]
        total = sum(len(p) for p in paths)
        stride = max(1, int(total // n_s))
        got = 0
        for rid, frames, r_rng in zip(robots, paths, s_rng.spawn(len(robots))):
            if got >= n_s:
                break
            start = int(r_rng.integers(stride))
            wanted = frames[start::stride][: n_s - got]
            if len(wanted) == 0:
                continue
            request, prev_of = wanted, {}
            if temporal:  # each wanted scan with the scan of the path's frame before it
                before = frames[np.maximum(np.searchsorted(frames, wanted) - 1, 0)]
                prev_of = dict(zip(wanted.tolist(), before.tolist()))
                request = np.unique(np.concatenate([wanted, before]))
            sims = {}
            robot_id, path = int(rid), None
            if det.train_follow_fraction > 0 and r_rng.random() < det.train_follow_fraction:
                lag = r_rng.uniform(det.train_follow_lag_min_s, det.train_follow_lag_max_s)
                path = lagged_path(robot_path(train, int(rid), cfg=sim_cfg.sensing), lag)
                robot_id = -1  # the followed pedestrian stays in the crowd, just ahead of the sensor
            for sf in scan_frames(train, scene.obstacles, robot_id, cfg=sim_cfg.sensing, rng=r_rng, frames=request,
                                  path=path):
                sims[sf.frame] = sf
                if temporal and sf.frame not in prev_of:
                    continue
                if path is not None and inside_a_body(sf):
                    continue  # the follower caught up with a still pedestrian, or someone crossed its spot
                scan, gt_id, gt_pos = sf.scan, sf.gt_id, sf.gt_pos
                idx, cut = scan_cutouts(scan, det, previous=sims[prev_of[sf.frame]].scan if temporal else None)
                lab, ign, off = scan_labels(scan, gt_id, gt_pos, idx,
                                            min_visible_rays=det.min_visible_rays)
                keep = ~ign
                n_ignored += int(ign.sum())
                cuts.append(cut[keep])
                labels.append(lab[keep])
                offsets.append(off[keep])
                scan_index.append(np.full(int(keep.sum()), len(scan_scene), dtype=np.int64))
                scan_scene.append(s_i)
                got += 1
                advance(1)
    n_pts = (2, cfg.detection.cutout_points) if temporal else (cfg.detection.cutout_points,)
    meta = dict(scan_index=np.concatenate(scan_index) if scan_index else np.zeros(0, dtype=np.int64),
                scene=np.asarray(scan_scene, dtype=np.int64), scene_names=[s.name for s in scenes],
                n_ignored=n_ignored)
    if not cuts:
        return np.zeros((0, *n_pts), np.float32), np.zeros(0, bool), np.zeros((0, 2), np.float32), meta
    return np.concatenate(cuts), np.concatenate(labels), np.concatenate(offsets), meta


def _losses(logit, offset, label, target, weight=None):
    import torch.nn.functional as F

    if weight is None:
        bce = F.binary_cross_entropy_with_logits(logit, label, reduction="mean")
    else:  # per-point weights (real scans count more than their share of points)
        bce = (F.binary_cross_entropy_with_logits(logit, label, reduction="none") * weight).sum() / weight.sum()
    pos = label > 0.5
    if bool(pos.any()):
        reg = F.smooth_l1_loss(offset[pos], target[pos], beta=SMOOTH_L1_BETA_M, reduction="mean")
    else:
        reg = logit.sum() * 0.0
    return bce, reg


def _evaluate(net, cut, label, target, *, batch: int) -> dict[str, float]:
    """Validation loss, point accuracy at p = 0.5, offset error of person points (m)."""
    import torch

    net.eval()
    logits, offs = [], []
    with torch.no_grad():
        for i in range(0, len(cut), batch):
            lg, of = net(cut[i:i + batch])
            logits.append(lg)
            offs.append(of)
    logit, off = torch.cat(logits), torch.cat(offs)
    bce, reg = _losses(logit, off, label, target)
    pos = label > 0.5
    err = (off[pos] - target[pos]).numpy().astype(np.float64)
    acc = float(((logit > 0) == pos).float().mean())
    return dict(val_loss=float(bce + REG_WEIGHT * reg), val_bce=float(bce), val_accuracy=float(acc),
                val_offset_err_m=float(np.mean(np.hypot(err[:, 0], err[:, 1]))) if len(err) else float("nan"),
                pos_sigma_m=float(np.sqrt(np.mean(err**2))) if len(err) else 0.1,
                val_points=int(len(cut)), val_person_points=int(pos.sum()))


def train_detector(
    scenes: Sequence[Scene], *, cfg: Config, rng: np.random.Generator, progress: Progress | None = None,
    channels: tuple[int, ...] | None = None, convs_per_block: int = 1,
    real: Sequence[Any] = (), real_weight: float = 1.0, real_person_weight: float = 1.0, init: dict[str, Any] | None = None,
    temporal: bool = False,
) -> tuple[dict[str, Any], list[dict[str, float]]]:
    """Train :class:`~socialfg.detection.learned.DrSpaamNet` on simulated training-split scans.

    Loss: BCE with logits on the person label + ``REG_WEIGHT`` x smooth-L1 (beta
    ``SMOOTH_L1_BETA_M``) on the offsets of person points. Adam (``train_lr``), cosine-decayed
    over ``train_epochs`` epochs of ``train_batch`` points. 10 % of the *scans* are held out.

    Choice: no ``pos_weight`` (person points are ~15-25 % of the points, not rare enough to
    need it, and unweighted BCE keeps the probabilities calibrated, so ``score_threshold`` means
    what it says). Randomness: weights are initialised and batches shuffled from one explicit
    ``torch.Generator`` seeded from ``rng``; torch's global seed is never touched.

    Args:
        scenes: loaded scenes (their training splits are used).
        cfg: configuration (``cfg.detection.train_*`` and cutout settings).
        rng: root randomness for data and training.
        progress: optional ``progress(stage, total) -> advance(n)``.
        channels, convs_per_block: architecture (default ``DEFAULT_CHANNELS``, 1).
        real: annotated real scans of *training* bags
            (:class:`socialfg.evaluation.real_scans.AnnotatedScans`); their points
            (:func:`socialfg.detection.real_training.real_training_data`) join the simulated ones, 10 %
            of their scans held out too; each real point's classification loss weighs ``real_weight``
            (a real person point ``real_weight * real_person_weight``).
        init: a checkpoint payload to start from (fine-tuning; its architecture is kept).
        temporal: a two-channel network over the scan and the previous one (``in_channels`` 2 in the
            checkpoint); the real points then need each annotated scan's previous scan.
    Returns:
        payload: the checkpoint (``format``, ``config``, ``state_dict``, ``metrics``) for
        :func:`save_checkpoint`; history: one dict per epoch (train loss and validation metrics).
    """
    import torch

    from socialfg.detection.learned import CHECKPOINT_FORMAT, DEFAULT_CHANNELS, DEFAULT_MEMORY_K, DrSpaamNet

    prog = progress or _no_progress
    det = cfg.detection
    data_rng, split_rng, torch_rng = rng.spawn(3)
    if init is not None:
        temporal = int(init["config"].get("in_channels", 1)) == 2
    cut, label, offset, meta = generate_training_data(scenes, cfg=cfg, n_scans=det.train_scans,
                                                      rng=data_rng, progress=progress, temporal=temporal)
    if len(cut) == 0 or not label.any():
        raise InputError("train_detector: the scenes gave no person points to train on")
    n_scans = len(meta["scene"])
    weight = np.ones(len(cut), dtype=np.float32)
    scan_index = meta["scan_index"]
    n_real = 0
    if real:
        from socialfg.detection.real_training import real_training_data

        rc, rl, ro, rmeta = real_training_data(real, det, temporal=temporal)
        n_real = int(len(rc))
        cut, label, offset = np.concatenate([cut, rc]), np.concatenate([label, rl]), np.concatenate([offset, ro])
        # real person points are few (a leg is ~10 returns, the room ~600): weighed up on their own
        w_real = np.where(rl, real_weight * real_person_weight, real_weight).astype(np.float32)
        weight = np.concatenate([weight, w_real])
        scan_index = np.concatenate([scan_index, rmeta["scan_index"] + n_scans])
        n_scans += rmeta["n_scans"]
    val_scans = split_rng.permutation(n_scans)[: max(1, int(round(VAL_FRACTION * n_scans)))]
    is_val = np.isin(scan_index, val_scans)
    g = torch.Generator().manual_seed(int(torch_rng.integers(0, 2**62)))

    if init is not None:
        from socialfg.detection.learned import build_network

        chans = tuple(init["config"]["channels"])
        convs_per_block = int(init["config"].get("convs_per_block", 1))
        net = build_network(init, path="init")
    else:
        chans = tuple(channels) if channels else DEFAULT_CHANNELS
        net = DrSpaamNet(det.cutout_points, channels=chans, convs_per_block=convs_per_block,
                         in_channels=2 if temporal else 1)
        net.init_weights(g)
    x_tr, x_va = torch.from_numpy(cut[~is_val]), torch.from_numpy(cut[is_val])
    y_tr = torch.from_numpy(label[~is_val].astype(np.float32))
    y_va = torch.from_numpy(label[is_val].astype(np.float32))
    o_tr, o_va = torch.from_numpy(offset[~is_val]), torch.from_numpy(offset[is_val])
    w_tr = torch.from_numpy(weight[~is_val]) if real else None
    n = len(x_tr)
    batch = int(det.train_batch)
    steps = max(1, -(-n // batch))
    opt = torch.optim.Adam(net.parameters(), lr=det.train_lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=det.train_epochs * steps)
    advance = prog("training", det.train_epochs * steps)
    history: list[dict[str, float]] = []
    for epoch in range(det.train_epochs):
        net.train()
        perm = torch.randperm(n, generator=g)
        total = 0.0
        for b in range(steps):
            sel = perm[b * batch:(b + 1) * batch]
            logit, off = net(x_tr[sel])
            bce, reg = _losses(logit, off, y_tr[sel], o_tr[sel], None if w_tr is None else w_tr[sel])
            loss = bce + REG_WEIGHT * reg
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(sel)
            advance(1)
        row = dict(epoch=epoch + 1, train_loss=total / n, **_evaluate(net, x_va, y_va, o_va, batch=4 * batch))
        history.append(row)
        log.info("epoch %d: %s", epoch + 1, row)
    final = history[-1]
    metrics = {k: v for k, v in final.items() if k != "epoch"}
    metrics.update(train_points=int(n), train_person_points=int(y_tr.sum()), scans=int(n_scans),
                   ignored_points=int(meta["n_ignored"]), scenes=", ".join(meta["scene_names"]),
                   seed=int(cfg.seed), real_bags=", ".join(a.name for a in real), real_points=n_real,
                   real_weight=float(real_weight) if real else 0.0,
                   real_person_weight=float(real_person_weight) if real else 0.0)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": {"cutout_window_m": float(det.cutout_window_m), "cutout_points": int(det.cutout_points),
                   "cutout_depth_m": float(det.cutout_depth_m), "channels": list(chans),
                   "convs_per_block": int(convs_per_block), "memory_k": DEFAULT_MEMORY_K,
                   "in_channels": 2 if temporal else 1},
        "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        "metrics": metrics,
    }
    return payload, history


def save_checkpoint(payload: dict[str, Any], path: str | Path) -> None:
    """Write a checkpoint atomically (temporary file in the same folder, then rename)."""
    import torch

    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
