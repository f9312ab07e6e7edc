"""Held-out recalibration of q (imputation.recalibrate): a Platt re-fit of the fitted logit."""
from __future__ import annotations

import numpy as np
import pytest

from socialfg.imputation.calibration import calibration_logit, fit_calibration, recalibrate
from socialfg.types import Calibration


def _draw(rng, n, a, b, c):
    f = rng.normal(size=(n, 2))
    z = a * f[:, 0] + c * f[:, 1] + b
    return f, rng.random(n) < 1 / (1 + np.exp(-z))


def test_recalibrate_recovers_a_shifted_and_scaled_logit():
    """Train on sigma(2 f + 0.5 g - 1); held-out data follow sigma(0.5 * that - 1): the re-fit
    calibration is the held-out one (weights x 0.5, intercept 0.5 * -1 - 1)."""
    rng = np.random.default_rng(0)
    f, y = _draw(rng, 40000, 2.0, -1.0, 0.5)
    cal = fit_calibration(f, y, label_radius_m=0.5)
    assert cal.a == pytest.approx(2.0, abs=0.1) and cal.context[0] == pytest.approx(0.5, abs=0.05)
    fv, yv = _draw(rng, 40000, 1.0, -1.5, 0.25)
    new = recalibrate(cal, fv, yv)
    assert new.a == pytest.approx(1.0, abs=0.08)
    assert new.context[0] == pytest.approx(0.25, abs=0.04)
    assert new.b == pytest.approx(-1.5, abs=0.08)


def test_recalibrate_without_samples_or_drift_changes_nothing():
    rng = np.random.default_rng(1)
    f, y = _draw(rng, 20000, 1.5, 0.3, -0.7)
    cal = fit_calibration(f, y, label_radius_m=0.5)
    assert recalibrate(cal, np.empty((0, 2)), np.empty(0)) is cal
    same = recalibrate(cal, f, y)  # the data it was fitted on: alpha = 1, beta = 0
    np.testing.assert_allclose([same.a, same.b, *same.context], [cal.a, cal.b, *cal.context], atol=1e-6)


def test_calibration_logit_checks_its_columns():
    cal = Calibration(2.0, 1.0, context=(0.5,))
    np.testing.assert_allclose(calibration_logit(cal, np.array([[1.0, 2.0]])), [2.0 + 1.0 + 1.0])
    with pytest.raises(Exception, match="feature columns"):
        calibration_logit(cal, np.ones((3, 3)))
