"""Input checks for scans handed to a detector (bad input must give a clear error, issue 3).

:class:`~socialfg.types.Scan` accepts NaN ranges on purpose (a driver may emit them); every
detector calls :func:`check_scan` first so that the error names the offending ray.
"""
from __future__ import annotations

import numpy as np

from socialfg.errors import ShapeError
from socialfg.types import Scan


def check_scan(scan: Scan) -> None:
    """Reject scans a detector cannot read.

    Valid ranges are finite and ``>= 0``, or ``+inf`` (no return: beyond range or a dropout).

    Args:
        scan: the scan.
    Raises:
        ShapeError: ``angles`` and ``ranges`` of different lengths, or the first ray whose range is
            NaN, negative or ``-inf`` (the message names its index and value).
    """
    angles = np.asarray(scan.angles)
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    if angles.shape != ranges.shape or ranges.ndim != 1:
        raise ShapeError(f"scan at t={scan.t:g} s: expected angles and ranges of the same shape (R,), "
                         f"found {angles.shape} and {ranges.shape}")
    bad = np.isnan(ranges) | (ranges < 0.0)  # -inf < 0
    if bad.any():
        i = int(np.argmax(bad))
        raise ShapeError(f"scan at t={scan.t:g} s: ranges[{i}] = {ranges[i]}: expected a range >= 0 m "
                         f"or +inf (no return); {int(bad.sum())} bad ray(s)")
