"""Is a method worse (or better) than another beyond the noise of the robots drawn?

The tables score every method on the same robots, frames and detections, so the per-robot MSE
differences are paired. The verdict is a one-sided Student test on their mean at 95 %: *worse*
when the lower confidence bound of ``mean(method - reference)`` is above 0, *better* when the
upper bound is below 0, otherwise neither (the difference is within the robots' noise).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.stats import t as student_t

CONFIDENCE = 0.95


def paired_bounds(method: Sequence[float], reference: Sequence[float], *,
                  confidence: float = CONFIDENCE) -> tuple[float, float]:
    """One-sided ``confidence`` bounds (lower, upper) of the mean per-robot difference
    ``method - reference``; (-inf, inf) with fewer than 2 robots.

    Raises:
        ValueError: the two sequences differ in length.
    """
    a = np.asarray(method, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired_bounds: expected two (n,) sequences, found {a.shape} and {b.shape}")
    n = len(a)
    if n < 2:
        return -np.inf, np.inf
    d = a - b
    half = student_t.ppf(confidence, n - 1) * d.std(ddof=1) / np.sqrt(n)
    return float(d.mean() - half), float(d.mean() + half)


def paired_verdict(method: Sequence[float], reference: Sequence[float], *,
                   confidence: float = CONFIDENCE) -> str:
    """``"worse"``, ``"better"`` or ``""`` (within the robots' noise): see the module docstring."""
    lower, upper = paired_bounds(method, reference, confidence=confidence)
    return "worse" if lower > 0 else "better" if upper < 0 else ""
