"""Tests for socialfg.imputation.shadow: the scan-shadow context features of q, on hand-made cells."""
import numpy as np
import pytest

from socialfg.errors import ShapeError
from socialfg.imputation.occupancy import (BASE_CONTEXT_FEATURES, CONTEXT_FEATURES, context_features,
                                           logit_offset)
from socialfg.imputation.shadow import DEPTH_EDGES_M, SHADOW_FEATURES, near_rows, shadow_features
from socialfg.types import Calibration, GridSpec

GRID = GridSpec(np.array([-4.0, -4.0]), 2.0, (16, 16))  # 0.5 m cells, centres at -3.75 .. 3.75
ROBOT = np.zeros(2)
NB = len(DEPTH_EDGES_M) + 1


def _flat(xy):
    iy, ix, inside = GRID.to_index(np.asarray(xy, dtype=float).reshape(-1, 2))
    assert inside.all()
    return iy * GRID.shape[1] + ix


def _centres(cells):
    return GRID.centers().reshape(-1, 2)[cells]


def _row(name):
    return SHADOW_FEATURES.index(name)


def test_names_and_count():
    assert len(SHADOW_FEATURES) == 2 * NB + 1 + 7 + 7
    assert CONTEXT_FEATURES[:3] == BASE_CONTEXT_FEATURES
    assert len(set(SHADOW_FEATURES)) == len(SHADOW_FEATURES)


def test_depth_bins_behind_a_person_and_behind_an_unexplained_return():
    # Cell centres on the +x axis (y = 0.25): the returns are chosen per cell.
    cells = _flat([[3.25, 0.25], [3.75, 0.25], [1.75, 0.25], [-3.25, 0.25]])
    sr = np.full(GRID.shape, np.inf)
    rho = np.hypot([3.25, 3.75, 1.75], 0.25)
    sr.ravel()[cells[0]] = 2.0             # a return at 2 m: the person at (2.1, 0.1) -> behind the person, 1.26 m deep
    sr.ravel()[cells[1]] = rho[1] - 0.45   # a return 0.45 m in front, nobody there -> unexplained, bin 0.3-0.6
    sr.ravel()[cells[2]] = rho[2] + 0.1    # the return just beyond the cell, 0.3 m from the person: theirs, depth < 0 -> bin 0-0.3
    det = np.array([[2.1, 0.1]])
    f = shadow_features(_centres(cells), det, ROBOT, sr.ravel()[cells])
    onehot = f[: 2 * NB + 1]
    np.testing.assert_array_equal(onehot.sum(axis=0), 1.0)  # exactly one kind-and-depth per cell
    assert f[_row("behind_person_1_1.5m"), 0] == 1.0
    assert f[_row("behind_unexplained_0.3_0.6m"), 1] == 1.0
    assert f[_row("behind_person_0_0.3m"), 2] == 1.0
    assert f[_row("no_return"), 3] == 1.0
    # steps of the distance to the nearest believed person and to the robot
    d_person = np.hypot([3.25 - 2.1, 3.75 - 2.1, 1.75 - 2.1, -3.25 - 2.1], [0.15, 0.15, 0.15, 0.15])
    for s in (0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0):
        np.testing.assert_array_equal(f[_row(f"person_within_{s:g}m")], d_person < s)
    rho_all = np.hypot([3.25, 3.75, 1.75, -3.25], 0.25)
    for s in range(1, 8):
        np.testing.assert_array_equal(f[_row(f"robot_within_{s:g}m")], rho_all < s)


def test_without_believed_people_every_return_is_unexplained():
    cells = _flat([[3.25, 0.25]])
    sr = np.full(GRID.shape, 2.0)
    f = shadow_features(_centres(cells), np.zeros((0, 2)), ROBOT, sr.ravel()[cells])
    assert f[_row("behind_unexplained_1_1.5m"), 0] == 1.0
    assert f[_row("person_within_2m"), 0] == 0.0


def test_context_features_cells_equal_the_full_grid():
    rng = np.random.default_rng(4)
    sr = np.where(rng.random(GRID.shape) < 0.2, np.inf, rng.uniform(0.5, 6.0, GRID.shape))
    det = rng.uniform(-3, 3, (5, 2))
    n = len(CONTEXT_FEATURES)
    full = context_features(GRID, det, ROBOT, n=n, shadow_range=sr)
    cells = np.sort(rng.choice(GRID.shape[0] * GRID.shape[1], 40, replace=False))
    part = context_features(GRID, det, ROBOT, cells=cells, n=n, shadow_range=sr)
    np.testing.assert_array_equal(part, full.reshape(n, -1)[:, cells])
    np.testing.assert_array_equal(full[:3], context_features(GRID, det, ROBOT))  # the base rows unchanged
    coef = tuple(rng.normal(size=n))
    off = logit_offset(Calibration(1.0, -0.3, context=coef), GRID, det, ROBOT, shadow_range=sr)
    np.testing.assert_allclose(off, -0.3 + np.tensordot(np.asarray(coef), full, axes=1))


def test_shadow_coefficients_need_the_shadow_range():
    cal = Calibration(1.0, 0.0, context=(0.1,) * len(CONTEXT_FEATURES))
    with pytest.raises(ShapeError, match="shadow_range"):
        logit_offset(cal, GRID, np.zeros((0, 2)), ROBOT)
    with pytest.raises(ShapeError, match="coefficients"):
        logit_offset(Calibration(1.0, 0.0, context=(0.1,) * 5), GRID, np.zeros((0, 2)), ROBOT)
    with pytest.raises(ShapeError, match="features asked"):
        context_features(GRID, np.zeros((0, 2)), ROBOT, n=7)


def test_calibration_samples_and_q_with_the_shadow_of_a_real_scan():
    """A simulated scan of two people: with ``shadow_features`` the calibration samples carry the
    tie product and every context feature, and q from a calibration with 32 context weights is
    the logistic of exactly those features (here on the cells of the samples)."""
    from dataclasses import replace

    from socialfg.config import ImputationConfig, SensingConfig
    from socialfg.imputation import build_state, calibration_samples
    from socialfg.sensing import blind_spot_grid, body_circles, local_grid, simulate_scan
    from socialfg.ties.lookup import TieLookup
    from socialfg.types import Communities, Detections, Obstacles, TieModel

    scfg = replace(SensingConfig(), body_model="body")
    people = np.array([[2.0, 0.3], [3.5, -1.0]])
    circles, owner = body_circles(people, np.zeros_like(people), np.zeros(2), np.array([1, 2]), 0.0, cfg=scfg)
    scan = simulate_scan(np.zeros(3), circles, owner, Obstacles(), t=0.0, cfg=scfg)
    grid = local_grid(np.zeros(2), scfg)
    blind = blind_spot_grid(scan, grid, cfg=scfg)
    det = Detections(0.0, people[:1], [[1.0, 0.0]], [np.eye(2) * 0.01], [1.0], [0])  # the second person is untracked
    com = Communities(np.zeros(1, np.int64), [[1.0, 0.0]], np.ones((1, *grid.shape)), grid)
    r_edges, t_edges = np.linspace(0, 5, 21), np.linspace(-np.pi, np.pi, 37)
    u = np.full((20, 36), 1 / (np.pi * 25))
    lk = TieLookup(TieModel(r_edges, t_edges, u, u), cells_per_m=16, sensor_sigma_m=0.1)
    icfg = ImputationConfig(r_nav_m=6.0, shadow_features="all")
    f, y = calibration_samples(det, com, blind, lk, people[1:], robot_pos=np.zeros(2), cfg=icfg, label_radius_m=0.5,
                               max_samples=10**6, context=True)
    assert f.shape[1] == 1 + len(CONTEXT_FEATURES)
    behind_untracked = f[:, 1 + 3 + SHADOW_FEATURES.index("behind_unexplained_0_0.3m")] == 1
    behind_tracked = f[:, 1 + 3 + len(DEPTH_EDGES_M) + 1:1 + 3 + 2 * (len(DEPTH_EDGES_M) + 1)].any(axis=1)
    assert behind_untracked.any() and behind_tracked.any()
    assert y[behind_untracked].mean() > 0.9  # right behind the untracked person's return: that person
    assert y[behind_tracked].mean() == 0.0  # in the tracked person's shadow nobody hides
    old, _ = calibration_samples(det, com, blind, lk, people[1:], robot_pos=np.zeros(2),
                                 cfg=replace(icfg, shadow_features="off"), label_radius_m=0.5, max_samples=10**6,
                                 context=True)
    np.testing.assert_array_equal(old, f[:, :4])  # the base features unchanged
    near, _ = calibration_samples(det, com, blind, lk, people[1:], robot_pos=np.zeros(2),
                                  cfg=replace(icfg, shadow_features="near"), label_radius_m=0.5, max_samples=10**6,
                                  context=True)
    rows = 4 + near_rows()
    assert [SHADOW_FEATURES[r - 4] for r in rows] == [
        "behind_unexplained_0_0.3m", "behind_unexplained_0.3_0.6m", "behind_unexplained_0.6_1m",
        "behind_person_0_0.3m", "behind_person_0.3_0.6m", "behind_person_0.6_1m"]
    np.testing.assert_array_equal(near[:, rows], f[:, rows])
    np.testing.assert_array_equal(near[:, :4], f[:, :4])
    rest = np.setdiff1d(np.arange(4, f.shape[1]), rows)
    assert not near[:, rest].any() and f[:, rest].any()
    coef = np.random.default_rng(0).normal(0, 0.3, len(CONTEXT_FEATURES))
    cal = Calibration(0.7, -0.2, context=tuple(coef))
    st = build_state(det, com, blind, lk, cal, cfg=icfg, robot_pos=np.zeros(2))
    live = np.flatnonzero(st.base.ravel() > 0)
    ctx = context_features(grid, det.pos, np.zeros(2), cells=live, n=len(CONTEXT_FEATURES),
                           shadow_range=blind.shadow_range)
    z = 0.7 * st.L.reshape(1, -1)[0, live] - 0.2 + coef @ ctx
    np.testing.assert_allclose(st.q.ravel()[live], st.base.ravel()[live] / (1 + np.exp(-z)), rtol=1e-12, atol=1e-15)
