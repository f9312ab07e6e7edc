r"""The imputation gate: impute only in frames where it pays (issue 5, beyond the paper).

The paper's method hurt on sparse scenes (its own code: MSE ratio 1.68 against Vanilla-MOT on
ETH). The gate decides per frame from one feature, the *detected density*

.. math:: \rho = \frac{\#\{\text{detections within } r_{nav} \text{ of the robot}\}}{\pi r_{nav}^2}
          \quad [\text{people}/\text{m}^2],

and opens when :math:`\rho \ge \rho^*`. The threshold :math:`\rho^*` is learned (:func:`fit_gate`)
on simulated robots of the *validation* part of the recording (``data.validation_fraction``,
:func:`socialfg.data.validation_part`): frames the calibration of q was not fitted on, later in
time, as the test part is. Without a validation part it falls back to the calibration's own
simulated training robots (in-sample, optimistic). For every such frame the MSE
gain of imputation over the detections alone, :math:`g_f = \mathrm{MSE}_{vanilla} - \mathrm{MSE}_{ties}`;
:math:`\rho^*` maximises the total gain :math:`\sum_{f: \rho_f \ge \rho^*} g_f` over the frames' own
densities among the thresholds whose frames gain with confidence, and is :math:`+\infty` (never
impute) when no threshold qualifies. Confidence: the frames of one simulated robot are correlated,
so the unit is the robot: with :math:`G_r` the summed gain of robot r's frames above the
threshold, the one-sided 95 % Student lower bound :math:`\bar G - t_{0.95, R-1}\, s_G / \sqrt{R}`
over the R robots must be > 0. Why: on the sparse HERMES run uo-050 the best threshold by total
gain alone opened the gate on a handful of training frames and then cost 10 % MSE on the test
split; treating a robot's frames as independent overstates the confidence. And the bound must
hold for the threshold *chosen* among hundreds (familywise, :func:`fit_gate`): on pure noise, 6
robots × 40 frames with no gain anywhere, testing each threshold on its own at 95 % opened the gate
in 41 % of 200 draws; the min-p sign-flip test opens it in 4 % (tests/imputation/test_gate.py).
Why density:
ties only carry information where people walk close enough to be tied, and an unseen area holds
about :math:`\rho` people per m²; why learned: the break-even density depends on the scene and on
the detector.

``imputation.gate = false`` turns the gate off (the paper's ungated method, always impute).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.stats import t as student_t

from socialfg.errors import ShapeError

#: Confidence of the one-sided lower bound on the per-robot gain.
CONFIDENCE = 0.95


def detected_density(det_pos: NDArray, robot_pos: NDArray, *, r_nav_m: float) -> float:
    """People per m² detected within ``r_nav_m`` of the robot (the gate's feature, module docstring)."""
    p = np.asarray(det_pos, dtype=np.float64).reshape(-1, 2)
    n = int(np.count_nonzero(np.linalg.norm(p - np.asarray(robot_pos).reshape(1, 2), axis=1) <= r_nav_m))
    return n / (math.pi * r_nav_m**2)


def fit_gate(density: NDArray, gain: NDArray, groups: NDArray | None = None, *,
             confidence: float = CONFIDENCE, familywise: bool = True,
             rng: np.random.Generator | None = None, strata: NDArray | None = None) -> float:
    r"""The density threshold :math:`\rho^*` that maximises the summed MSE gain (module docstring).

    With ``familywise`` the confidence holds for the threshold *chosen*, not only for each one on
    its own: scanning hundreds of candidate thresholds, each tested at 95 %, some pass by chance
    (beyond the paper). A candidate qualifies only when the one-sided Student p-value of its
    per-robot gains, :math:`t = \bar G / (s_G/\sqrt{R})`, is also below the ``1 - confidence``
    quantile of :math:`\min_\rho p` under sign flips of the robots' gains (the min-p
    randomisation test: under "imputing neither helps nor hurts" a robot's gain is as likely
    negative as positive). Every flip pattern is enumerated up to :data:`MAX_EXACT_GROUPS` robots,
    else :data:`N_FLIPS` are drawn from ``rng``.

    Args:
        density: (F,) detected density of each frame, people/m².
        gain: (F,) MSE of the detections alone minus MSE with imputation, same frames.
        groups: (F,) the simulated robot of each frame (None: every frame its own group).
        confidence: of the one-sided lower bound (0.5 = the total gain alone decides).
        familywise: also require the min-p sign-flip test (above).
        rng: draws the flip patterns when there are more than :data:`MAX_EXACT_GROUPS` robots
            (None: ``default_rng(0)``, deterministic).
        strata: (F,) the source recording of each frame (a pooled model; None: one source). A
            threshold then also needs, in every source with at least two robots above it, a
            summed gain >= 0: no recording of the pool may lose where the gate opens
            (``imputation.gate_per_source``, beyond the paper; a robot belongs to one source).
    Returns:
        :math:`\rho^*` (people/m²): one of the frames' densities, or ``inf`` when no threshold's
        frames gain with confidence.
    Raises:
        ShapeError: mismatched or empty inputs.
    """
    d = np.asarray(density, dtype=np.float64).reshape(-1)
    g = np.asarray(gain, dtype=np.float64).reshape(-1)
    if d.shape != g.shape or len(d) == 0:
        raise ShapeError(f"fit_gate: expected two equal non-empty (F,) arrays, found {d.shape} and {g.shape}")
    grp = np.arange(len(d)) if groups is None else np.asarray(groups).reshape(-1)
    if grp.shape != d.shape:
        raise ShapeError(f"fit_gate: expected groups of shape {d.shape}, found {grp.shape}")
    _, gi = np.unique(grp, return_inverse=True)
    n_groups = int(gi.max()) + 1
    order = np.argsort(-d, kind="stable")
    ds, go, gg = d[order], g[order], gi[order]
    # per threshold (frames at least as dense as each one), the summed gain of every group
    per_group = np.zeros((len(ds), n_groups))
    per_group[np.arange(len(ds)), gg] = go
    per_group = np.cumsum(per_group, axis=0)
    total = per_group.sum(axis=1)
    present = np.cumsum(np.eye(n_groups, dtype=bool)[gg], axis=0) > 0  # groups with a frame above
    n = present.sum(axis=1)
    mean = np.where(n > 0, total / np.maximum(n, 1), 0.0)
    dev = np.where(present, per_group - mean[:, None], 0.0)
    sd = np.sqrt((dev**2).sum(axis=1) / np.maximum(n - 1, 1))
    tq = student_t.ppf(confidence, np.maximum(n - 1, 1))
    lower = mean - tq * sd / np.sqrt(np.maximum(n, 1))
    # ties in density: the threshold admits every frame of that density, so take the last of a run
    last = np.r_[ds[1:] != ds[:-1], True]
    ok = last & (lower > 0) & (n >= 2) & (total > 0)
    if strata is not None and ok.any():
        st = np.asarray(strata).reshape(-1)
        if st.shape != d.shape:
            raise ShapeError(f"fit_gate: expected strata of shape {d.shape}, found {st.shape}")
        _, si = np.unique(st, return_inverse=True)
        group_stratum = np.zeros(n_groups, dtype=np.int64)
        group_stratum[gi] = si  # one source per robot
        onehot = np.eye(int(si.max()) + 1)[group_stratum]  # (groups, S)
        s_gain = per_group @ onehot  # (thresholds, S) summed gain of each source above each threshold
        s_n = present.astype(np.float64) @ onehot  # robots of each source above each threshold
        ok &= np.all((s_n < 2) | (s_gain >= 0.0), axis=1)
    if ok.any() and familywise:
        cand = last & (n >= 2)
        ok &= _passes_min_p(per_group, n, cand, confidence=confidence, rng=rng)
    if not ok.any():
        return math.inf
    best = int(np.flatnonzero(ok)[np.argmax(total[ok])])
    return float(ds[best])


#: Robots up to which every sign-flip pattern is enumerated (2^12 = 4096); beyond, N_FLIPS are drawn.
MAX_EXACT_GROUPS = 12
N_FLIPS = 2000


def _t_stat(sums: NDArray, n: NDArray, sumsq: NDArray) -> NDArray:
    """(C, M) Student t of the mean per-robot gain: ``sums`` (C, M) the summed robot gains of C
    thresholds under M flip patterns, ``n`` (C,) robots present, ``sumsq`` (C,) their squares'
    sum (a flip does not change it). Zero spread: +inf for a positive mean, -inf otherwise."""
    nn = np.maximum(n, 2).astype(np.float64)[:, None]
    mean = sums / nn
    se = np.sqrt(np.maximum(sumsq[:, None] - nn * mean**2, 0.0) / (nn - 1) / nn)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(se > 0, mean / np.where(se > 0, se, 1.0), np.where(mean > 0, np.inf, -np.inf))


def _passes_min_p(per_group: NDArray, n: NDArray, cand: NDArray, *, confidence: float,
                  rng: np.random.Generator | None) -> NDArray:
    """(T,) bool: thresholds whose one-sided Student p-value is below the ``1 - confidence``
    quantile of min-p over sign flips (min-p rather than max-t: thresholds with few robots have
    heavy-tailed t, which would otherwise set the critical value alone)."""
    g = per_group[cand]  # (C, R) summed gain per robot above each candidate; 0 where absent
    nc = n[cand]
    sumsq = (g**2).sum(axis=1)  # unchanged by flips
    df = np.maximum(nc - 1, 1)[:, None]
    r = g.shape[1]
    if r <= MAX_EXACT_GROUPS:
        flips = 1.0 - 2.0 * ((np.arange(2**r)[:, None] >> np.arange(r)[None, :]) & 1)
    else:
        gen = rng if rng is not None else np.random.default_rng(0)
        flips = np.vstack([np.ones((1, r)), gen.choice([-1.0, 1.0], size=(N_FLIPS - 1, r))])
    min_p = np.empty(len(flips))
    for i in range(0, len(flips), 256):  # (C, chunk) at a time
        min_p[i:i + 256] = student_t.sf(_t_stat(g @ flips[i:i + 256].T, nc, sumsq), df).min(axis=0)
    crit = np.quantile(min_p, 1.0 - confidence)
    out = np.zeros(len(per_group), dtype=bool)
    out[np.flatnonzero(cand)] = student_t.sf(_t_stat(g.sum(axis=1)[:, None], nc, sumsq), df)[:, 0] < crit
    return out


def gate_open(det_pos: NDArray, robot_pos: NDArray, *, threshold: float, r_nav_m: float) -> bool:
    """Whether to impute in this frame: detected density at least ``threshold`` people/m²."""
    return detected_density(det_pos, robot_pos, r_nav_m=r_nav_m) >= threshold
