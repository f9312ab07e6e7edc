"""Social ties: where one agent stands as seen by another, paper §Social Ties, Eq. 1."""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import ShapeError
from socialfg.geometry import to_local

logger = logging.getLogger(__name__)


def social_tie(pos_i: NDArray, heading_i: NDArray, pos_j: NDArray) -> NDArray:
    r"""Where j stands as seen by i: paper Eq. 1 (eq:social-tie), :math:`R_i^\top (x_j - x_i)`.

    Args:
        pos_i, pos_j: (N, 2) float64, metres, world frame.
        heading_i: (N,) float64, radians, world frame.
    Returns:
        (N, 2) float64, metres, agent i's frame (x forward, y left).
    Raises:
        ShapeError: the inputs do not have the shapes above.
    """
    pi = np.asarray(pos_i, dtype=np.float64)
    pj = np.asarray(pos_j, dtype=np.float64)
    hi = np.asarray(heading_i, dtype=np.float64)
    if pi.ndim != 2 or pi.shape[1] != 2 or pj.shape != pi.shape or hi.shape != pi.shape[:1]:
        raise ShapeError(
            f"social_tie: expected pos_i (N, 2), heading_i (N,), pos_j (N, 2), "
            f"found {pi.shape}, {hi.shape}, {pj.shape}"
        )
    return to_local(pj, pi, hi)
