"""Ground-truth and estimated occupancy maps by Gaussian kernels (paper §Performance Evaluation)."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from socialfg.types import GridSpec


def occupancy_kde(points: NDArray, grid: GridSpec, *, sigma_m: float) -> NDArray:
    r"""Occupancy map :math:`\pi(x) = \min(1, \sum_i \exp(-\|x - p_i\|^2 / 2\sigma^2))`.

    The paper builds pi "by Kernel Density Estimation ... Gaussian kernels centered at the location
    of each agent with sigma = 0.5 m" without saying how kernels are scaled.
    Choice: unnormalised kernels with peak 1, summed and clipped at 1, so pi reads as an occupancy
    probability in [0, 1] independent of the grid resolution (a density normalised to unit mass would
    make the MSE depend on cell size). Evaluated separably (exp(-dx^2) exp(-dy^2)) in O(P (H + W)).

    Args:
        points: (P, 2) float64, metres, world frame.
        grid: the map's grid.
        sigma_m: kernel standard deviation, metres (paper: 0.5).
    Returns:
        (H, W) float64 in [0, 1].
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return np.zeros(grid.shape)
    gx = np.exp(-((grid.xs()[None, :] - pts[:, :1]) ** 2) / (2 * sigma_m**2))  # (P, W)
    gy = np.exp(-((grid.ys()[None, :] - pts[:, 1:]) ** 2) / (2 * sigma_m**2))  # (P, H)
    return np.minimum(1.0, gy.T @ gx)
