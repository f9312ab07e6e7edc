r"""Polar histograms of strong and absent ties, paper §Social Ties and §Implementation Details.

They estimate :math:`p(\delta \mid \tau=S, \mathcal{H})` and :math:`p(\delta \mid \tau=A, \mathcal{H})`
as densities per m² over the disk :math:`r < r_{max}` (paper: 25 cm x 10 degree bins on [0, 5 m]).
"""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter

from socialfg.config import TiesConfig
from socialfg.errors import ShapeError
from socialfg.ties.classify import dataset_ties
from socialfg.ties.lookup import mean_one_density
from socialfg.types import TieModel, Trajectories

logger = logging.getLogger(__name__)



def polar_edges(*, cfg: TiesConfig) -> tuple[NDArray, NDArray]:
    """Bin edges: (Br+1,) metres on [0, r_max] and (Bt+1,) radians on [-pi, pi]."""
    n_r = max(1, int(round(cfg.r_max_m / cfg.r_bin_m)))
    n_t = max(1, int(round(360.0 / cfg.theta_bin_deg)))
    return np.linspace(0.0, cfg.r_max_m, n_r + 1), np.linspace(-np.pi, np.pi, n_t + 1)


def _density(delta: NDArray, directed: NDArray, r_edges: NDArray, t_edges: NDArray,
             smoothing_bins: float) -> NDArray:
    """Counts -> (optionally smoothed) density per m² that integrates to 1 over the disk.

    A direction-free sample (``directed`` False) adds 1 / Bt to every angular bin of its ring."""
    r = np.hypot(delta[:, 0], delta[:, 1])
    th = np.arctan2(delta[:, 1], delta[:, 0])
    inside = r < r_edges[-1]
    keep = inside & directed
    counts, _, _ = np.histogram2d(r[keep], th[keep], bins=(r_edges, t_edges))
    ring, _ = np.histogram(r[inside & ~directed], bins=r_edges)
    counts += ring[:, None] / counts.shape[1]
    areas = 0.5 * np.diff(r_edges**2)[:, None] * np.diff(t_edges)[None, :]
    if counts.sum() == 0:
        return np.full(counts.shape, 1.0 / (math.pi * r_edges[-1] ** 2))
    if smoothing_bins > 0:
        # Reflect in r (no mass leaves through the centre or the rim), wrap in theta.
        counts = gaussian_filter(counts, sigma=smoothing_bins, mode=("reflect", "wrap"))
    return counts / (counts.sum() * areas)


def tie_model_from_samples(delta: NDArray, strong: NDArray, *, cfg: TiesConfig,
                           directed: NDArray | None = None) -> TieModel:
    """Polar histograms of tie samples, as densities per m² over the disk ``r < r_max``.

    Each class's counts are binned on ``r_bin_m`` x ``theta_bin_deg`` bins, optionally smoothed with
    a Gaussian of ``cfg.smoothing_bins`` bins (wrapping in theta, reflecting in r), and divided by
    the total count and the bin area, so that ``sum(density * bin_area) == 1``.

    Choice: a class with no samples gets the uniform-disk density ``1 / (pi r_max^2)`` (no
    information), so a model learned on data without strong ties still works downstream.
    Samples at ``r >= r_max`` are dropped (ties only exist below ``r_max``). A direction-free
    sample (its first agent has no heading, :func:`~socialfg.ties.classify.dataset_ties`) counts
    1 / Bt in every angular bin at its distance: "somewhere on this ring", which keeps the learned
    histograms independent of the recording's axes.

    Args:
        delta: (N, 2) float64, metres, frame of the first agent (x forward, y left).
        strong: (N,) bool, True for strong ties, False for absent ones.
        cfg: bins, smoothing and padding.
        directed: (N,) bool, False for direction-free samples (only their distance is used);
            None = all directed.
    Returns:
        The :class:`~socialfg.types.TieModel`; ``n_strong``/``n_absent`` count the samples.
    Raises:
        ShapeError: the inputs do not have the shapes above.
    """
    d = np.asarray(delta, dtype=np.float64)
    if d.size == 0:
        d = d.reshape(0, 2)
    s = np.asarray(strong, dtype=bool)
    dr = np.ones(s.shape, dtype=bool) if directed is None else np.asarray(directed, dtype=bool)
    if d.ndim != 2 or d.shape[1] != 2 or s.shape != d.shape[:1] or dr.shape != s.shape:
        raise ShapeError(f"tie_model_from_samples: expected delta (N, 2), strong (N,) and directed (N,), "
                         f"found {d.shape}, {s.shape}, {dr.shape}")
    if not np.all(np.isfinite(d)):
        raise ShapeError("tie_model_from_samples: delta contains NaN or inf")
    r_edges, t_edges = polar_edges(cfg=cfg)
    return TieModel(
        r_edges=r_edges,
        theta_edges=t_edges,
        strong=_density(d[s], dr[s], r_edges, t_edges, cfg.smoothing_bins),
        absent=_density(d[~s], dr[~s], r_edges, t_edges, cfg.smoothing_bins),
        padding=cfg.padding,
        n_strong=int(s.sum()),
        n_absent=int((~s).sum()),
    )


def learn_tie_model(traj: Trajectories, *, cfg: TiesConfig, frame_stride: int = 1) -> TieModel:
    """Tie histograms learned from a trajectory table (the training split), paper §Social Ties.

    Args:
        traj: the table.
        cfg: tie rules and bins.
        frame_stride: use every this many frames (1 = all).
    Returns:
        The :class:`~socialfg.types.TieModel`.
    """
    delta, strong, directed = dataset_ties(traj, cfg=cfg, frame_stride=frame_stride)
    model = tie_model_from_samples(delta, strong, cfg=cfg, directed=directed)
    logger.info("learned tie model from %s: %d strong, %d absent ties", traj.source or "table",
                model.n_strong, model.n_absent)
    return model


# The mean-one map (1 = no information) has one implementation, next to the rasters made from it.
mean_one = mean_one_density
