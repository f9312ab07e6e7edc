"""The ``learned`` detector: a DR-SPAAM-style 1-D CNN over per-point cutouts (torch, CPU).

Jia et al. 2020 (DR-SPAAM), paper §Implementation Details ("We use DR-SPAAM [...] a deep
learning-based person detector that detects persons (legs) in 2D range data sequences"):

1. every point with a return gets a cutout (:func:`~socialfg.detection.cutouts.make_cutouts`);
2. a small 1-D CNN (:class:`DrSpaamNet`) gives each point a person logit and the offset from the
   point to the person's centre in the point's polar frame (along the ray, across it), metres;
3. optionally (``use_memory``) a simplified spatial-attention memory blends each point's features
   with those of the previous scan (:func:`attend_memory`);
4. points with probability >= ``0.5 * score_threshold`` vote for a centre; votes are clustered
   greedily within ``vote_radius_m``; clusters are suppressed at ``learned_nms_radius_m``.

This is the only socialfg module that imports torch; the package must export it lazily.
The detector never reads ``Scan.hit_agent`` (ground truth).
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from socialfg._jit import HAVE_NUMBA, njit
from socialfg.config import DetectionConfig
from socialfg.detection.base import nms
from socialfg.detection.cutouts import from_polar_frame, point_xy, scan_cutouts
from socialfg.detection.validate import check_scan
from socialfg.errors import InputError
from socialfg.types import Detections, Scan

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "socialfg-drspaam-1"
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
DEFAULT_CHECKPOINT = CHECKPOINT_DIR / "drspaam_small.pt"  # simulated scans only (the README's simulated tables)
# simulated scans with clutter + the real training bags, fine-tuned from the above (make detector);
# smooth --bag's default: recorded scans are the real world
REAL_CHECKPOINT = CHECKPOINT_DIR / "drspaam_real.pt"
DEFAULT_CHANNELS = (16, 32, 64)
DEFAULT_MEMORY_K = 5  # memory: previous-scan rays within +-k of the current ray (DR-SPAAM: a window)
LEAKY_SLOPE = 0.1
CUTOUT_KEYS = ("cutout_window_m", "cutout_points", "cutout_depth_m")

class DrSpaamNet(nn.Module):
    """1-D CNN over cutouts: conv blocks (Conv1d-BatchNorm-LeakyReLU, max-pool /2), global average
    pooling, then two linear heads.

    Choice: DR-SPAAM's backbone has 4 blocks of 3 convs (64-128-256-512 channels); ours has
    ``len(channels)`` blocks of ``convs_per_block`` convs with far fewer channels so that one 720-ray
    scan runs in a few ms on one CPU thread. The heads are linear on the pooled features, so the
    memory's feature blend (:func:`attend_memory`) is also a blend of the heads' outputs.

    Args:
        n_points: cutout length (``cutout_points``).
        channels: output channels of each block.
        convs_per_block: 3-tap convolutions per block.
        in_channels: 1 (the scan's cutouts) or 2 (plus the previous scan's, :func:`temporal_cutouts`).
    """

    def __init__(self, n_points: int, *, channels: tuple[int, ...] = DEFAULT_CHANNELS,
                 convs_per_block: int = 1, in_channels: int = 1) -> None:
        super().__init__()
        self.n_points = int(n_points)
        self.channels = tuple(int(c) for c in channels)
        self.convs_per_block = int(convs_per_block)
        self.in_channels = int(in_channels)
        layers: list[nn.Module] = []
        c_in = self.in_channels
        for c_out in self.channels:
            for _ in range(self.convs_per_block):
                layers += [nn.Conv1d(c_in, c_out, kernel_size=3, padding=1, bias=False),
                           nn.BatchNorm1d(c_out), nn.LeakyReLU(LEAKY_SLOPE)]
                c_in = c_out
            layers.append(nn.MaxPool1d(2, ceil_mode=True))
        self.backbone = nn.Sequential(*layers)
        self.feature_dim = c_in
        self.cls = nn.Linear(c_in, 1)
        self.reg = nn.Linear(c_in, 2)

    def init_weights(self, generator: torch.Generator) -> None:
        """Kaiming-uniform convolutions and linear layers from an explicit generator; zero biases."""
        for m in self.modules():
            if isinstance(m, (nn.Conv1d, nn.Linear)):
                nn.init.kaiming_uniform_(m.weight, a=LEAKY_SLOPE, nonlinearity="leaky_relu", generator=generator)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, nn.BatchNorm1d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def features(self, cut: torch.Tensor) -> torch.Tensor:
        """(N, n_points) or (N, in_channels, n_points) float32 cutouts -> (N, C) pooled features."""
        return self.backbone(cut.unsqueeze(1) if cut.dim() == 2 else cut).mean(dim=2)

    def heads(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, C) features -> person logit (N,) and offset (N, 2) metres (along, across the ray)."""
        return self.cls(feat).squeeze(1), self.reg(feat)

    def forward(self, cut: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.heads(self.features(cut))


def attend_memory(feat: torch.Tensor, idx: NDArray, prev_feat: torch.Tensor, prev_valid: NDArray, *,
                  k: int, alpha: float) -> torch.Tensor:
    r"""Simplified DR-SPAAM spatial-attention memory (one step).

    DR-SPAAM keeps a template :math:`T_{t-1}` per point, lets each current point attend to the
    template points within an angular window (softmax over learned embeddings' similarity) and
    updates :math:`T_t = \alpha f_t + (1 - \alpha) \sum_j w_j T_{t-1,j}`. Simplification: the
    similarity is the raw dot product of the backbone features scaled by :math:`1/\sqrt{C}` (no
    learned embedding), the window is the previous scan's rays within ``+-k`` of the current ray,
    there is no ego-motion compensation, and the network is trained without memory (single scans).
    Because our heads are linear, this amounts to an attention-weighted temporal smoothing of the
    predictions. Points with no valid neighbour keep their own features.

    Args:
        feat: (N, C) features of the current points.
        idx: (N,) int64 their ray indices.
        prev_feat: (R, C) the template of the previous scan, per ray.
        prev_valid: (R,) bool rays of the template that hold a point.
        k: half window, rays.
        alpha: weight of the current features (``memory_alpha``).
    Returns:
        (N, C) blended features (the new template at ``idx``).
    """
    n_rays, c = prev_feat.shape
    j = np.mod(np.asarray(idx)[:, None] + np.arange(-k, k + 1)[None, :], n_rays)  # (N, 2k+1)
    jt = torch.from_numpy(j)
    valid = torch.from_numpy(np.asarray(prev_valid)[j])
    nb = prev_feat[jt]  # (N, 2k+1, C)
    sim = (nb * feat[:, None, :]).sum(dim=2) / math.sqrt(c)
    sim = sim.masked_fill(~valid, float("-inf"))
    any_valid = valid.any(dim=1)
    w = torch.softmax(torch.where(any_valid[:, None], sim, torch.zeros_like(sim)), dim=1)
    w = torch.where(valid, w, torch.zeros_like(w))
    agg = (w[:, :, None] * nb).sum(dim=1)
    blended = alpha * feat + (1.0 - alpha) * agg
    return torch.where(any_valid[:, None], blended, feat)


def cluster_votes(centres: NDArray, prob: NDArray, *, radius_m: float,
                  support_votes: float = 0.0, compiled: bool = True) -> tuple[NDArray, NDArray, NDArray]:
    """Greedy vote clustering: take the most probable remaining vote, gather the remaining votes
    within ``radius_m`` of it, output their probability-weighted mean; repeat.

    Choice: the cluster's score is the *mean* probability of its members times the support
    factor ``1 - exp(-n / support_votes)`` (n = its votes; 0 disables it): it stays in [0, 1], and
    a lone confident point on clutter no longer outranks a person seen by both legs. Measured on
    the HERMES uo-180 test split (275 scans): AP@0.5 0.924 -> 0.940, peak F1 0.893 -> 0.922 with
    ``support_votes = 3``. The loop runs once per cluster (people), not per point.

    Args:
        centres: (V, 2) float64 voted centres, metres.
        prob: (V,) float64 person probabilities of the voting points.
        radius_m: gathering radius, metres (``vote_radius_m``).
        compiled: the numba loop when numba is present (false: the numpy loop, the reference).
    Returns:
        pos: (M, 2) float64 cluster centres; score: (M,) float64 in [0, 1]; n_votes: (M,) int64.
    """
    order = np.argsort(-prob, kind="stable")
    c, p = centres[order], prob[order]
    if compiled and HAVE_NUMBA and len(p):  # the same greedy loop compiled (issue 12)
        pos, score, count = _cluster_sorted(np.ascontiguousarray(c, dtype=np.float64),
                                            np.ascontiguousarray(p, dtype=np.float64), radius_m * radius_m,
                                            float(support_votes))
        return pos, score, count
    free = np.ones(len(p), dtype=bool)
    pos, score, count = [], [], []
    r2 = radius_m * radius_m
    for i in range(len(p)):
        if not free[i]:
            continue
        d = c - c[i]
        member = free & (d[:, 0] ** 2 + d[:, 1] ** 2 <= r2)
        free &= ~member
        w = p[member]
        pos.append((w[:, None] * c[member]).sum(axis=0) / w.sum())
        n = int(member.sum())
        score.append(w.mean() * (1.0 - np.exp(-n / support_votes)) if support_votes > 0 else w.mean())
        count.append(int(member.sum()))
    if not pos:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.asarray(pos), np.asarray(score), np.asarray(count, dtype=np.int64)


@njit(cache=True, nogil=True, error_model="numpy")  # 0 / 0 -> nan, as numpy
def _cluster_sorted(c, p, r2, support_votes):  # pragma: no cover - compiled
    """:func:`cluster_votes` on votes sorted by falling probability (sequential sums)."""
    n_v = len(p)
    free = np.ones(n_v, np.bool_)
    pos = np.empty((n_v, 2))
    score = np.empty(n_v)
    count = np.empty(n_v, np.int64)
    m = 0
    for i in range(n_v):
        if not free[i]:
            continue
        sw = swx = swy = 0.0
        n = 0
        for j in range(n_v):
            if free[j]:
                dx = c[j, 0] - c[i, 0]
                dy = c[j, 1] - c[i, 1]
                if dx * dx + dy * dy <= r2:
                    free[j] = False
                    sw += p[j]
                    swx += p[j] * c[j, 0]
                    swy += p[j] * c[j, 1]
                    n += 1
        pos[m, 0] = swx / sw
        pos[m, 1] = swy / sw
        mean = sw / n
        score[m] = mean * (1.0 - np.exp(-n / support_votes)) if support_votes > 0 else mean
        count[m] = n
        m += 1
    return pos[:m].copy(), score[:m].copy(), count[:m].copy()


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and check a ``socialfg-drspaam-1`` checkpoint (torch, ``weights_only=True``).

    Raises:
        InputError: missing or unreadable file, or not a socialfg DR-SPAAM checkpoint (one line
            naming the file).
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: detector checkpoint not found")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises pickle, zip and runtime errors alike
        raise InputError(f"{p}: not a readable torch checkpoint ({type(exc).__name__})") from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{p}: not a socialfg detector checkpoint (expected format {CHECKPOINT_FORMAT!r})")
    for key in ("config", "state_dict", "metrics"):
        if not isinstance(payload.get(key), dict):
            raise InputError(f"{p}: checkpoint lacks its {key!r} table")
    missing = [k for k in (*CUTOUT_KEYS, "channels") if k not in payload["config"]]
    if missing:
        raise InputError(f"{p}: checkpoint config lacks {', '.join(missing)}")
    return payload


def build_network(payload: dict[str, Any], *, path: str | Path) -> DrSpaamNet:
    """The :class:`DrSpaamNet` a checkpoint describes, with its weights, in eval mode.

    Raises:
        InputError: weights that do not fit the architecture (names the file).
    """
    cc = payload["config"]
    try:
        net = DrSpaamNet(int(cc["cutout_points"]), channels=tuple(int(c) for c in cc["channels"]),
                         convs_per_block=int(cc.get("convs_per_block", 1)), in_channels=int(cc.get("in_channels", 1)))
        net.load_state_dict(payload["state_dict"], strict=True)
    except (RuntimeError, TypeError, ValueError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: checkpoint weights do not match the DR-SPAAM model ({first})") from exc
    net.eval()
    return net


class LearnedDetector:
    """DR-SPAAM-style detector (implements the ``Detector`` protocol: ``reset()``, ``detect(scan)``).

    Args:
        cfg: detection config; ``cfg.checkpoint`` ("" = the shipped
            ``socialfg/detection/checkpoints/drspaam_small.pt``), the cutout settings (must match the
            checkpoint's), ``use_memory``, ``memory_alpha``, ``vote_radius_m``, ``learned_nms_radius_m``,
            ``score_threshold``.
        checkpoint: overrides ``cfg.checkpoint`` when given.

    Torch's thread count is left to the caller (``torch.set_num_threads``).

    Raises:
        InputError: missing or mismatching checkpoint.
    """

    def __init__(self, cfg: DetectionConfig, *, checkpoint: str | Path | None = None) -> None:
        path = Path(checkpoint) if checkpoint else (Path(cfg.checkpoint) if cfg.checkpoint else DEFAULT_CHECKPOINT)
        payload = load_checkpoint(path)
        cc = payload["config"]
        for key in CUTOUT_KEYS:
            want, have = float(getattr(cfg, key)), float(cc[key])
            if abs(want - have) > 1e-9:
                raise InputError(f"{path}: checkpoint was trained with {key}={have:g}, config has {want:g}")
        self.cfg = cfg
        self.path = path
        self.net = build_network(payload, path=path)
        self.metrics = dict(payload["metrics"])
        self.memory_k = int(cc.get("memory_k", DEFAULT_MEMORY_K))
        self.sigma_m = float(self.metrics.get("pos_sigma_m", 0.1))
        self.temporal = self.net.in_channels == 2
        self._prev: tuple[torch.Tensor, NDArray] | None = None
        self._prev_scan: Scan | None = None

    def reset(self) -> None:
        """Forget the memory and the previous scan (a new sequence starts)."""
        self._prev = None
        self._prev_scan = None

    def _cutouts(self, scan: Scan) -> tuple[NDArray, NDArray]:
        """One-channel cutouts, or with a temporal checkpoint two channels (the previous scan aligned
        to this one's rays; Choice: the first scan of a sequence is its own previous scan, so
        everything looks still there, as it would to a person who just opened their eyes)."""
        if not self.temporal:
            return scan_cutouts(scan, self.cfg)
        prev = self._prev_scan or scan
        self._prev_scan = scan
        return scan_cutouts(scan, self.cfg, previous=prev)

    def point_predictions(self, scan: Scan) -> tuple[NDArray, NDArray, NDArray]:
        """Per-point outputs for the points with a return.

        Returns:
            idx: (N,) int64 rays; prob: (N,) float64 person probability;
            centre: (N, 2) float64 voted person centre, metres, robot frame.
        """
        check_scan(scan)
        c = self.cfg
        idx, cut = self._cutouts(scan)
        if len(idx) == 0:
            if c.use_memory:
                self._prev = None
            return idx, np.zeros(0), np.zeros((0, 2))
        with torch.no_grad():
            feat = self.net.features(torch.from_numpy(cut))
            if c.use_memory:
                n_rays = len(scan.angles)
                if self._prev is not None and self._prev[0].shape[0] == n_rays:
                    feat = attend_memory(feat, idx, self._prev[0], self._prev[1], k=self.memory_k,
                                         alpha=c.memory_alpha)
                template = torch.zeros((n_rays, feat.shape[1]), dtype=feat.dtype)
                template[torch.from_numpy(idx)] = feat
                valid = np.zeros(n_rays, dtype=bool)
                valid[idx] = True
                self._prev = (template, valid)
            logit, offset = self.net.heads(feat)
        prob = torch.sigmoid(logit).numpy().astype(np.float64)
        off = offset.numpy().astype(np.float64)
        centre = point_xy(scan.angles, scan.ranges, idx) + from_polar_frame(off, scan.angles[idx])
        return idx, prob, centre

    def detect(self, scan: Scan) -> Detections:
        """People in one scan (world frame); ``vel`` = 0, ``cov`` = sigma^2 I, ``track_id`` = -1.

        sigma is the per-axis RMS vote error on the checkpoint's validation scans
        (``metrics["pos_sigma_m"]``).

        Raises:
            ShapeError: NaN or negative ranges.
        """
        c = self.cfg
        _, prob, centre = self.point_predictions(scan)
        vote = prob >= 0.5 * c.score_threshold
        pos, score, _ = cluster_votes(centre[vote], prob[vote], radius_m=c.vote_radius_m,
                                      support_votes=c.learned_support_votes)
        if len(pos):
            keep = np.sort(nms(pos, score, radius_m=c.learned_nms_radius_m))
            pos, score = pos[keep], score[keep]
        x, y, th = scan.pose
        ct, st = math.cos(th), math.sin(th)
        world = np.column_stack([x + ct * pos[:, 0] - st * pos[:, 1], y + st * pos[:, 0] + ct * pos[:, 1]])
        m = len(world)
        cov = np.broadcast_to(np.eye(2) * self.sigma_m**2, (m, 2, 2)).copy()
        return Detections(scan.t, world, np.zeros((m, 2)), cov, np.clip(score, 0.0, 1.0),
                          np.full(m, -1, dtype=np.int64))
