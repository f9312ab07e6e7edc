"""Tests for socialfg.detection.validate: scans a detector must refuse, with the bad ray named."""
import numpy as np
import pytest

from socialfg.config import DetectionConfig, SensingConfig
from socialfg.detection.geometric import GeometricDetector
from socialfg.detection.validate import check_scan
from socialfg.errors import InputError, ShapeError
from socialfg.sensing import scan_angles
from socialfg.types import Scan

ANGLES = scan_angles(SensingConfig())


def _scan(ranges) -> Scan:
    ranges = np.asarray(ranges, dtype=np.float64)
    return Scan(0.0, np.zeros(3), ANGLES[: len(ranges)], ranges, np.full(len(ranges), -1))


@pytest.mark.parametrize("bad", [np.nan, -0.5, -np.inf], ids=["nan", "negative", "minus-inf"])
def test_bad_range_raises_shape_error_naming_the_ray(bad):
    ranges = np.full(10, 3.0)
    ranges[7] = bad
    with pytest.raises(ShapeError, match=r"ranges\[7\]") as info:
        check_scan(_scan(ranges))
    assert isinstance(info.value, InputError)
    assert "\n" not in str(info.value)


def test_first_bad_ray_is_named():
    ranges = np.full(10, 3.0)
    ranges[[4, 8]] = np.nan
    with pytest.raises(ShapeError, match=r"ranges\[4\].*2 bad ray"):
        check_scan(_scan(ranges))


def test_plus_inf_and_zero_are_valid():
    ranges = np.full(10, np.inf)
    ranges[3] = 0.0
    ranges[5] = 2.0
    check_scan(_scan(ranges))


def test_mismatched_lengths():
    class Raw:  # a duck-typed scan that skipped Scan's own checks
        t = 0.0
        angles = np.zeros(5)
        ranges = np.zeros(4)

    with pytest.raises(ShapeError, match="same shape"):
        check_scan(Raw())


def test_detector_checks_its_input():
    ranges = np.full(len(ANGLES), np.inf)
    ranges[100] = np.nan
    with pytest.raises(ShapeError, match=r"ranges\[100\]"):
        GeometricDetector(DetectionConfig()).detect(_scan(ranges))
