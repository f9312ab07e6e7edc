"""The imputation gate: a density threshold learned from the MSE gain on training frames."""
import math

import numpy as np
import pytest

from socialfg.errors import ShapeError
from socialfg.imputation.gate import detected_density, fit_gate, gate_open


def test_detected_density_counts_only_within_r_nav():
    det = np.array([[1.0, 0.0], [0.0, 7.9], [8.5, 0.0]])
    assert detected_density(det, np.zeros(2), r_nav_m=8.0) == pytest.approx(2 / (math.pi * 64))


def test_fit_gate_finds_the_break_even_density():
    # imputing pays in dense frames (gain > 0 above 0.1 people/m^2) and hurts in sparse ones
    rng = np.random.default_rng(0)
    dens = rng.uniform(0.0, 0.2, 400)
    gain = np.where(dens >= 0.1, 1.0, -1.0) + rng.normal(0, 0.05, 400)
    thr = fit_gate(dens, gain)
    assert 0.095 < thr <= 0.105
    assert gate_open(np.zeros((30, 2)), np.ones(2), threshold=thr, r_nav_m=8.0)  # 30 / 201 m^2 = 0.15


def test_fit_gate_closes_when_imputation_never_pays():
    assert fit_gate(np.array([0.1, 0.2, 0.3]), np.array([-1.0, -0.5, 0.2 - 0.3])) == math.inf
    assert not gate_open(np.zeros((100, 2)), np.zeros(2), threshold=math.inf, r_nav_m=8.0)


def test_fit_gate_opens_everywhere_when_imputation_always_pays():
    dens = np.array([0.01, 0.02, 0.3])
    assert fit_gate(dens, np.array([0.1, 0.12, 0.1])) == pytest.approx(0.01)


def test_fit_gate_stays_closed_on_a_gain_that_is_only_noise():
    rng = np.random.default_rng(1)
    dens = rng.uniform(0.0, 0.1, 60)
    gain = rng.normal(0.0, 1.0, 60) + 0.05  # a tiny mean gain, far inside the noise
    assert fit_gate(dens, gain) == math.inf
    # the total gain alone would open it somewhere
    assert fit_gate(dens, gain, confidence=0.5, familywise=False) < math.inf


def test_fit_gate_counts_robots_not_frames():
    """Many frames of one lucky robot do not make a confident gain when the other robots lose."""
    dens = np.full(60, 0.2)
    gain = np.r_[np.full(40, 1.0), np.full(10, -1.0), np.full(10, -1.5)]  # robot 0 gains, 1 and 2 lose
    robots = np.r_[np.zeros(40), np.ones(10), np.full(10, 2)]
    # frames as independent, each threshold on its own: open
    assert fit_gate(dens + np.linspace(0, 1e-3, 60), gain, familywise=False) < math.inf
    assert fit_gate(dens + np.linspace(0, 1e-3, 60), gain, robots, familywise=False) == math.inf
    assert fit_gate(dens + np.linspace(0, 1e-3, 60), gain, robots) == math.inf


def _robots_frames(rng, n_robots, n_frames, robot_gain):
    dens = rng.uniform(0.0, 0.3, n_robots * n_frames)
    robots = np.repeat(np.arange(n_robots), n_frames)
    return dens, robots, robot_gain[robots] + rng.normal(0.0, 1.0, len(dens))


def test_familywise_gate_stays_closed_on_noise_that_opens_one_threshold_at_a_time():
    """Six robots, no gain anywhere: over 200 draws, testing each of ~240 thresholds at 95 % opens
    the gate far more often than 5 %; the min-p sign-flip test keeps it near 5 %."""
    rng = np.random.default_rng(3)
    opened = np.zeros(2)
    for _ in range(200):
        dens, robots, gain = _robots_frames(rng, 6, 40, np.zeros(6))
        opened += [fit_gate(dens, gain, robots, familywise=False) < math.inf, fit_gate(dens, gain, robots) < math.inf]
    per_threshold, familywise = opened / 200
    assert per_threshold > 0.15 and familywise <= 0.08, (per_threshold, familywise)


def test_familywise_gate_opens_on_a_gain_every_robot_shows():
    """Six robots that all gain where the crowd is dense (density >= 0.1): the gate opens there."""
    rng = np.random.default_rng(4)
    dens = rng.uniform(0.0, 0.3, 240)
    robots = np.repeat(np.arange(6), 40)
    gain = np.where(dens >= 0.1, 1.0, -1.0) + rng.normal(0.0, 0.3, 240)
    assert 0.09 < fit_gate(dens, gain, robots) <= 0.12


def test_fit_gate_rejects_mismatched_input():
    with pytest.raises(ShapeError):
        fit_gate(np.zeros(3), np.zeros(2))
    with pytest.raises(ShapeError):
        fit_gate(np.zeros(0), np.zeros(0))


def test_gate_per_source_keeps_a_losing_source_closed():
    """A pooled gate: source A gains at 0.15 and 0.25 /m², source B loses at 0.15. Pooled, the
    best threshold is 0.15 (A's gain outweighs B's loss); per source it is 0.25, where B has no
    frames, so no recording of the pool loses where the gate opens."""
    import numpy as np

    from socialfg.imputation.gate import fit_gate

    dens, gain, robot, source = [], [], [], []
    for r in range(6):  # source A
        dens += [0.25, 0.15]
        gain += [1.0 + 0.1 * r, 0.5]
        robot += [r, r]
        source += [0, 0]
    for r in range(4):  # source B
        dens += [0.15, 0.14]
        gain += [-0.3 - 0.02 * r, -0.1]
        robot += [100 + r, 100 + r]
        source += [1, 1]
    d, g, rb = np.array(dens), np.array(gain), np.array(robot)
    assert fit_gate(d, g, rb) == 0.15
    assert fit_gate(d, g, rb, strata=np.array(source)) == 0.25
    assert fit_gate(d, g, rb, strata=np.zeros(len(d))) == 0.15  # one source: the pooled rule
