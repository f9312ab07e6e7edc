"""Normalised entropy of tie histograms, paper §Analysis of Tie Patterns."""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import InputError, ShapeError
from socialfg.types import TieModel

logger = logging.getLogger(__name__)


def normalized_entropy(density: NDArray, bin_areas: NDArray) -> float:
    r"""Normalised entropy of a polar histogram, paper §Analysis of Tie Patterns (Eq. entropy).

    .. math::
        \bar H(p) = -\sum_{r,\theta} p^{r\theta} \log\left(\frac{p^{r\theta}}{A^{r\theta}}\right)
        \Big/ H_{max}, \qquad H_{max} = \log A^{R, 2\pi} = \log(\pi R^2)

    with :math:`p^{r\theta}` = density x area, the probability of bin (r, theta), and
    :math:`A^{r\theta}` its area in m². The numerator is the differential entropy of the piecewise
    constant density, largest (= log of the disk area) for the uniform disk, so the uniform disk
    gives exactly 1. Empty bins contribute 0 (``0 log 0 = 0``).

    Choice: ``p`` is renormalised to sum to 1. The value is not bounded below by 0: a distribution
    concentrated on bins smaller than 1 m² has a negative differential entropy (lowest value
    ``log(A_min) / H_max``). The disk must be larger than 1 m² (``pi R^2 > 1``, i.e. R > 0.56 m) for
    ``H_max > 0``; below that the normalisation is meaningless and we raise. R = 5 m gives
    H_max = log(78.5) = 4.36.

    Args:
        density: (Br, Bt) float64, per m², >= 0.
        bin_areas: (Br, Bt) float64, m², > 0.
    Returns:
        The normalised entropy (1 = uniform disk; lower = more structured).
    Raises:
        ShapeError: shapes differ, negative or non-finite values.
        InputError: empty histogram, or total area <= 1 m².
    """
    d = np.asarray(density, dtype=np.float64)
    a = np.asarray(bin_areas, dtype=np.float64)
    if d.shape != a.shape:
        raise ShapeError(f"normalized_entropy: density {d.shape} and bin_areas {a.shape} differ")
    if not (np.all(np.isfinite(d)) and np.all(d >= 0) and np.all(a > 0)):
        raise ShapeError("normalized_entropy: density must be finite and >= 0, bin areas > 0")
    p = d * a
    total = p.sum()
    if total <= 0:
        raise InputError("normalized_entropy: histogram has no mass")
    h_max = math.log(a.sum())
    if h_max <= 0:
        raise InputError(f"normalized_entropy: total area {a.sum():.3g} m^2 must exceed 1 m^2")
    p = p / total
    nz = p > 0
    h = -np.sum(p[nz] * np.log(p[nz] / a[nz]))
    return float(h / h_max)


def tie_entropies(model: TieModel) -> dict[str, float]:
    """Normalised entropy of both histograms of a model: ``{"strong": …, "absent": …}``."""
    areas = model.bin_areas()
    return {kind: normalized_entropy(getattr(model, kind), areas) for kind in ("strong", "absent")}
