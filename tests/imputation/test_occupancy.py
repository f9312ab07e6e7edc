"""occupancy_map and the incremental OccupancyState (paper Eq. product_p(ties), Alg. 1 lines 5-17, 24)."""
import numpy as np
import pytest

from socialfg.config import ImputationConfig
from socialfg.errors import ShapeError
from socialfg.imputation import build_state, occupancy_map
from socialfg.imputation.occupancy import _q, agent_headings, detection_logs, detection_logs_at, logit_offset
from socialfg.ties.lookup import TieLookup
from socialfg.types import BlindSpotGrid, Calibration, Communities, Detections, GridSpec, TieModel

GRID = GridSpec.around(np.zeros(2), half_size_m=8, cells_per_m=8)


def _random_scene(seed=0, m=30, k=3):
    rng = np.random.default_rng(seed)
    r_edges = np.linspace(0, 5, 21)
    t_edges = np.linspace(-np.pi, np.pi, 37)
    tm = TieModel(r_edges, t_edges, rng.gamma(0.5, size=(20, 36)), rng.gamma(2.0, size=(20, 36)))
    lk = TieLookup(tm, cells_per_m=16, sensor_sigma_m=0.1)
    pos = rng.uniform(-7, 7, (m, 2))
    vel = rng.normal(size=(m, 2))
    vel[0] = 0.0  # a still detection
    labels = np.arange(m) % k
    cv = np.stack([vel[labels == j].mean(0) for j in range(k)])
    terr = rng.random((k, *GRID.shape))
    terr /= terr.sum(0)
    com = Communities(labels, cv, terr, GRID)
    c = GRID.centers()
    ang = np.arctan2(c[..., 1], c[..., 0])
    pu = ((np.sin(3 * ang) > 0.3) | (np.hypot(c[..., 0], c[..., 1]) > 6)).astype(float)
    blind = BlindSpotGrid(GRID, pu, pu == 0)
    det = _dets(pos, vel)
    return det, com, blind, lk


def _dets(pos, vel):
    m = len(pos)
    return Detections(0.0, pos, vel, np.tile(np.eye(2) * 0.01, (m, 1, 1)), np.ones(m), np.arange(m))


def test_q_is_a_probability_and_zero_where_seen_or_not_walkable():
    det, com, blind, lk = _random_scene()
    walk = np.ones(GRID.shape, bool)
    walk[:, :20] = False
    q = occupancy_map(det, com, blind, lk, Calibration(1.0, 0.0), cfg=ImputationConfig(), walkable=walk).q
    assert q.min() >= 0.0 and q.max() <= 1.0
    assert np.all(q[blind.seen_free] == 0.0)
    assert np.all(q[~walk] == 0.0)
    assert q.max() > 0.5


def test_walkable_ignored_when_disabled():
    det, com, blind, lk = _random_scene()
    walk = np.zeros(GRID.shape, bool)
    cfg = ImputationConfig(use_walkable=False)
    q = occupancy_map(det, com, blind, lk, Calibration(), cfg=cfg, walkable=walk).q
    assert q.max() > 0


def test_body_exclusion_around_detections():
    det, com, blind, lk = _random_scene()
    q = occupancy_map(det, com, blind, lk, Calibration(), cfg=ImputationConfig()).q
    c = GRID.centers()
    for p in det.pos:
        near = np.hypot(c[..., 0] - p[0], c[..., 1] - p[1]) <= 0.35
        assert np.all(q[near] == 0.0)


def test_no_information_gives_sigmoid_of_b():
    det, com, blind, lk = _random_scene()
    empty = _dets(np.zeros((0, 2)), np.zeros((0, 2)))
    com0 = Communities(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, *GRID.shape)), GRID)
    q = occupancy_map(empty, com0, blind, lk, Calibration(1.0, -1.0), cfg=ImputationConfig()).q
    np.testing.assert_allclose(q, blind.p_unseen / (1 + np.e), atol=1e-12)


def test_single_agent_term_matches_lookup_by_hand():
    """One detection, one community: q = p_unseen * sigmoid(a * log strong + b)."""
    det, com, blind, lk = _random_scene(m=1, k=1)
    com1 = Communities(np.zeros(1, np.int64), det.vel, np.ones((1, *GRID.shape)), GRID)
    cfg = ImputationConfig(min_separation_m=0.0)
    cal = Calibration(0.7, 0.2)
    q = occupancy_map(det, com1, blind, lk, cal, cfg=cfg).q
    head = agent_headings(det.vel, np.zeros(1, np.int64), det.vel)[0]  # NaN when slow: no heading
    pts = GRID.centers().reshape(-1, 2)
    lg = lk.log_values("strong", det.pos[0], head, pts).reshape(GRID.shape)
    ref = blind.p_unseen / (1 + np.exp(-(0.7 * lg + 0.2)))
    # nearest-node lookups from two formulas may differ at rare rounding ties
    assert np.mean(np.isclose(q, ref, atol=1e-9)) > 0.999


def test_incremental_update_equals_full_recompute():
    det, com, blind, lk = _random_scene(seed=3)
    cfg = ImputationConfig()
    cal = Calibration(0.8, -0.3)
    st = build_state(det, com, blind, lk, cal, cfg=cfg)
    cells = [(64, 64, 0), (10, 120, 2), (0, 0, 1), (127, 30, 0), (70, 66, 1)]
    for iy, ix, k in cells:
        st.add_agent(iy, ix, k)
    vpos = np.array([GRID.origin + (np.array([ix, iy]) + 0.5) / GRID.cells_per_m for iy, ix, _ in cells])
    vk = np.array([k for _, _, k in cells])
    det2 = _dets(np.vstack([det.pos, vpos]), np.vstack([det.vel, com.velocity[vk]]))
    com2 = Communities(np.r_[com.labels, vk], com.velocity, com.territory, GRID)
    full = build_state(det2, com2, blind, lk, cal, cfg=cfg)
    live = full.base > 0  # a built state holds L where q can be > 0 (0 elsewhere)
    assert live.sum() > 500
    np.testing.assert_allclose(st.L[:, live], full.L[:, live], atol=1e-9, rtol=0)
    np.testing.assert_allclose(st.q, full.q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(st.q, occupancy_map(det2, com2, blind, lk, cal, cfg=cfg).q, atol=1e-9, rtol=0)


def test_mismatched_labels_raise():
    det, com, blind, lk = _random_scene()
    bad = Communities(com.labels[:-1], com.velocity, com.territory, GRID)
    with pytest.raises(ShapeError):
        occupancy_map(det, bad, blind, lk, Calibration(), cfg=ImputationConfig())


def test_logs_at_chosen_cells_are_the_full_grid_sums_to_the_last_bit():
    """build_state computes L only where base > 0; each cell's sum must be the reference's number."""
    det, com, blind, lk = _random_scene(seed=5, m=25, k=4)
    pos = np.vstack([det.pos, [[9.5, 0.0], [-30.0, 3.0]]])  # one disk half off the grid, one far off it
    vel = np.vstack([det.vel, [[1.0, 0.0], [0.0, 1.0]]])
    labels = np.r_[com.labels, 1, 2]
    head = agent_headings(vel, labels, com.velocity)
    head[3] = np.nan  # an agent without a heading reads the direction-free maps
    full = detection_logs(GRID, lk, pos, head, labels, 4).reshape(4, -1)
    rng = np.random.default_rng(0)
    for cells in (np.arange(GRID.shape[0] * GRID.shape[1]), np.sort(rng.choice(full.shape[1], 700, replace=False)),
                  np.array([0, full.shape[1] - 1]), np.zeros(0, np.int64)):
        at = detection_logs_at(GRID, lk, pos, head, labels, 4, cells)
        assert at.shape == (4, len(cells)) and np.array_equal(at, full[:, cells])


def test_state_q_equals_the_full_grid_formula_with_context_features():
    det, com, blind, lk = _random_scene(seed=6)
    cal = Calibration(0.8, -0.4, context=(-0.3, 0.5, -0.05))
    walk = np.ones(GRID.shape, bool)
    walk[:, :30] = False
    robot = np.array([0.5, -0.2])
    cfg = ImputationConfig()
    st = build_state(det, com, blind, lk, cal, cfg=cfg, walkable=walk, robot_pos=robot)
    head = agent_headings(det.vel, com.labels, com.velocity)
    L = detection_logs(GRID, lk, det.pos, head, com.labels, com.k)
    b = logit_offset(cal, GRID, det.pos, robot)  # every cell
    phi_half = 0.5 * com.territory
    ref = np.empty(GRID.shape)
    _q(L, phi_half, phi_half.sum(0), st.base, 0.5 * cal.a, 0.5 * b, out=ref)
    live = st.base > 0
    assert 0.05 < live.mean() < 0.9
    np.testing.assert_allclose(st.q, ref, rtol=0, atol=1e-15)  # tanh's last bit may differ by position
    assert np.all(st.q[~live] == 0.0)
    assert np.array_equal(st.b[live], b[live]) and np.all(st.b[~live] == cal.b)
