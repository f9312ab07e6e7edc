"""Paired per-robot verdicts: worse / better than the reference beyond the robots' noise."""
import numpy as np
import pytest

from socialfg.evaluation.paired import paired_bounds, paired_verdict


def test_bounds_match_the_student_table():
    """d = 1, 2, 3: mean 2, s = 1, t(0.95, 2) = 2.919986 -> 2 -/+ 1.685854."""
    lo, hi = paired_bounds([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    assert lo == pytest.approx(2 - 2.919986 / np.sqrt(3), abs=1e-6)
    assert hi == pytest.approx(2 + 2.919986 / np.sqrt(3), abs=1e-6)


@pytest.mark.parametrize("method, reference, verdict", [
    ([1.1, 2.2, 3.1], [1.0, 2.0, 3.0], "worse"),     # every robot a little worse
    ([0.9, 1.8, 2.9], [1.0, 2.0, 3.0], "better"),
    ([1.5, 1.5, 3.5, 2.5], [1.0, 2.0, 3.0, 3.0], ""),  # +0.5, -0.5, +0.5, -0.5: noise
    ([5.0], [1.0], ""),                                # one robot says nothing
    ([2.0, 3.0], [2.0, 3.0], ""),                      # identical
])
def test_verdicts(method, reference, verdict):
    assert paired_verdict(method, reference) == verdict


def test_one_large_gain_among_losses_is_noise():
    """Four robots 10 % worse and one much better: the mean is better, the verdict is neither."""
    ref = np.ones(5)
    assert paired_verdict([1.1, 1.1, 1.1, 1.1, 0.2], ref) == ""
    with pytest.raises(ValueError):
        paired_bounds([1.0, 2.0], [1.0])
