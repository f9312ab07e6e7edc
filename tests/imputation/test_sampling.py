"""impute: paper Alg. 1, sampling virtual agents from q."""
import numpy as np

from socialfg.config import ImputationConfig
from socialfg.imputation import build_state, impute
from socialfg.ties.lookup import TieLookup
from socialfg.types import BlindSpotGrid, Calibration, Communities, Detections, GridSpec, TieModel

GRID = GridSpec.around(np.zeros(2), half_size_m=8, cells_per_m=8)
R_EDGES = np.arange(0.0, 5.0001, 0.25)
T_EDGES = np.linspace(-np.pi, np.pi, 37)


def _line_model() -> TieModel:
    """Strong ties of a single file: mass at delta = (+-k, 0), k = 1..4, plus 5 % background
    outside the personal space r < 0.5 m (no one stands that close)."""
    area = TieModel(R_EDGES, T_EDGES, np.ones((20, 36)), np.ones((20, 36))).bin_areas()
    mass = np.zeros((20, 36))
    for k in range(1, 5):
        rb = [4 * k - 1, 4 * k]  # bins on both sides of r = k
        mass[np.ix_(rb, [17, 18])] += 1.0  # ahead: theta in [-10, 10) deg
        mass[np.ix_(rb, [0, 35])] += 1.0  # behind: theta near +-180 deg
    bg = area.copy()
    bg[:2] = 0.0
    mass = 0.95 * mass / mass.sum() + 0.05 * bg / bg.sum()
    absent = np.full((20, 36), 1.0 / (np.pi * 25.0))
    return TieModel(R_EDGES, T_EDGES, mass / area, absent)


def _dets(pos, vel):
    m = len(pos)
    return Detections(0.0, pos, vel, np.tile(np.eye(2) * 0.01, (m, 1, 1)), np.ones(m), np.arange(m))


def _corridor(hidden=np.array([0.0, 0.0])):
    xs = np.arange(-5.0, 6.0)
    people = np.stack([xs, np.zeros_like(xs)], 1)
    seen = np.hypot(*(people - hidden).T) > 1e-9
    pos = people[seen]
    vel = np.tile([1.0, 0.0], (len(pos), 1))
    det = _dets(pos, vel)
    com = Communities(np.zeros(len(pos), np.int64), np.array([[1.0, 0.0]]), np.ones((1, *GRID.shape)), GRID)
    c = GRID.centers()
    unseen = np.hypot(c[..., 0] - hidden[0], c[..., 1] - hidden[1]) < 1.0
    blind = BlindSpotGrid(GRID, unseen.astype(float), ~unseen)
    lk = TieLookup(_line_model(), cells_per_m=16, sensor_sigma_m=0.1)
    return det, com, blind, lk


def test_corridor_hidden_person_is_imputed_in_every_hypothesis():
    hidden = np.array([0.0, 0.0])
    det, com, blind, lk = _corridor(hidden)
    cfg = ImputationConfig(hypotheses=5)
    q0, hyps = impute(det, com, blind, lk, Calibration(), robot_pos=np.array([0.0, -3.0]), cfg=cfg,
                      rng=np.random.default_rng(7))
    assert len(hyps) == 5
    hits = 0
    for h in hyps:
        assert len(h) >= 1
        d = np.hypot(*(h.pos - hidden).T)
        hits += bool(np.any(d < 0.5))
        iy, ix, inside = GRID.to_index(h.pos)
        assert np.all(inside) and not np.any(blind.seen_free[iy, ix])  # none in the seen-free region
        np.testing.assert_allclose(h.vel, [[1.0, 0.0]] * len(h))
        assert np.all(h.community == 0)
        np.testing.assert_allclose(h.cov, np.tile(np.eye(2) * 0.01, (len(h), 1, 1)))
        assert np.isfinite(h.error)
    assert hits >= 4
    assert q0.q[GRID.to_index(hidden)[0][0], GRID.to_index(hidden)[1][0]] > 0.5


def test_claim_places_one_agent_per_hidden_person():
    """With the kernel target, a virtual agent explains the occupancy it adds: no stacking."""
    hidden = np.array([0.0, 0.0])
    det, com, blind, lk = _corridor(hidden)
    cal = Calibration(target="kernel", kernel_sigma_m=0.5)
    counts, spacing = {}, {}
    for claim in (True, False):
        cfg = ImputationConfig(hypotheses=5, claim=claim)
        _, hyps = impute(det, com, blind, lk, cal, robot_pos=np.array([0.0, -3.0]), cfg=cfg,
                         rng=np.random.default_rng(3))
        counts[claim] = [int(np.sum(np.hypot(*(h.pos - hidden).T) < 1.0)) for h in hyps]
        spacing[claim] = min(np.min(np.linalg.norm(h.pos[:, None] - h.pos[None], axis=-1)
                                    + 99 * np.eye(len(h))) for h in hyps)
        for h in hyps:
            assert np.any(np.hypot(*(h.pos - hidden).T) < 0.5)
    # q <= 1, so an agent is only added where 1 - exp(-d^2 / 2 sigma^2) > eps_s = 0.5 for every
    # earlier agent at distance d: d > sigma sqrt(2 ln 2) = 0.589 m (known answer).
    assert spacing[True] > 0.5 * np.sqrt(2 * np.log(2)) - 0.02
    assert spacing[False] < 0.5  # the paper's update alone stacks agents at the body exclusion
    assert all(a < b for a, b in zip(counts[True], counts[False]))


def test_hypotheses_replay_to_a_full_recompute():
    """The state after a hypothesis equals the maps of the detections plus its virtual agents."""
    det, com, blind, lk = _corridor()
    cfg = ImputationConfig(hypotheses=2, eps_s=0.05, claim=False)  # the paper's update alone
    _, hyps = impute(det, com, blind, lk, Calibration(1.0, 2.0), robot_pos=np.zeros(2), cfg=cfg,
                     rng=np.random.default_rng(1))
    for h in hyps:
        st = build_state(det, com, blind, lk, Calibration(1.0, 2.0), cfg=cfg)
        iy, ix, _ = GRID.to_index(h.pos)
        for a, b, k in zip(iy, ix, h.community):
            st.add_agent(int(a), int(b), int(k))
        det2 = _dets(np.vstack([det.pos, h.pos]), np.vstack([det.vel, h.vel]))
        com2 = Communities(np.r_[com.labels, h.community], com.velocity, com.territory, GRID)
        full = build_state(det2, com2, blind, lk, Calibration(1.0, 2.0), cfg=cfg)
        np.testing.assert_allclose(st.q, full.q, atol=1e-9, rtol=0)
        # stopping rule: nothing above eps_s within r_nav after the last agent (or max_virtual reached)
        c = GRID.centers()
        nav = np.hypot(c[..., 0], c[..., 1]) <= cfg.r_nav_m
        assert len(h) == cfg.max_virtual or full.q[nav].max() <= cfg.eps_s


def _random_scene():
    rng = np.random.default_rng(5)
    tm = TieModel(R_EDGES, T_EDGES, rng.gamma(0.5, size=(20, 36)), rng.gamma(2.0, size=(20, 36)))
    lk = TieLookup(tm, cells_per_m=16, sensor_sigma_m=0.1)
    m, k = 30, 3
    pos = rng.uniform(-7, 7, (m, 2))
    vel = rng.normal(size=(m, 2))
    labels = np.arange(m) % k
    cv = np.stack([vel[labels == j].mean(0) for j in range(k)])
    terr = rng.random((k, *GRID.shape))
    terr /= terr.sum(0)
    c = GRID.centers()
    ang = np.arctan2(c[..., 1], c[..., 0])
    pu = ((np.sin(3 * ang) > 0.3) | (np.hypot(c[..., 0], c[..., 1]) > 6)).astype(float)
    return _dets(pos, vel), Communities(labels, cv, terr, GRID), BlindSpotGrid(GRID, pu, pu == 0), lk


def test_same_seed_same_hypotheses_different_seed_different():
    det, com, blind, lk = _random_scene()
    cfg = ImputationConfig(hypotheses=4)
    cal = Calibration(1.0, -2.0)
    run = lambda seed: impute(det, com, blind, lk, cal, robot_pos=np.zeros(2), cfg=cfg,
                              rng=np.random.default_rng(seed))[1]
    a, b, c = run(11), run(11), run(12)
    for ha, hb in zip(a, b):
        np.testing.assert_array_equal(ha.pos, hb.pos)
        np.testing.assert_array_equal(ha.community, hb.community)
        assert ha.error == hb.error
    assert any(len(ha) != len(hc) or not np.array_equal(ha.pos, hc.pos) for ha, hc in zip(a, c))
    assert len({tuple(map(tuple, h.pos)) for h in a}) > 1  # hypotheses differ from each other


def test_no_virtual_agents_when_q_never_exceeds_eps_s():
    det, com, blind, lk = _random_scene()
    q0, hyps = impute(det, com, blind, lk, Calibration(1.0, -50.0), robot_pos=np.zeros(2),
                      cfg=ImputationConfig(hypotheses=3), rng=np.random.default_rng(0))
    assert q0.q.max() <= 0.5
    assert all(len(h) == 0 for h in hyps)
    assert all(h.pos.shape == (0, 2) and h.error == 0.0 for h in hyps)


def test_max_virtual_and_separation():
    det, com, blind, lk = _random_scene()
    cfg = ImputationConfig(hypotheses=2, max_virtual=7)
    _, hyps = impute(det, com, blind, lk, Calibration(1.0, 5.0), robot_pos=np.zeros(2), cfg=cfg,
                     rng=np.random.default_rng(0))
    for h in hyps:
        assert len(h) == 7
        allp = np.vstack([det.pos, h.pos])
        d = np.hypot(*(allp[:, None] - h.pos[None]).transpose(2, 0, 1))
        d[len(det.pos) + np.arange(len(h)), np.arange(len(h))] = np.inf
        assert d.min() > cfg.min_separation_m


def test_no_detections_uses_a_pseudo_community():
    det, com, blind, lk = _random_scene()
    empty = _dets(np.zeros((0, 2)), np.zeros((0, 2)))
    com0 = Communities(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, *GRID.shape)), GRID)
    _, hyps = impute(empty, com0, blind, lk, Calibration(1.0, 1.0), robot_pos=np.zeros(2),
                     cfg=ImputationConfig(hypotheses=2, max_virtual=5), rng=np.random.default_rng(0))
    assert all(len(h) >= 1 and np.all(h.community == 0) and np.all(h.vel == 0) for h in hyps)


def test_closed_gate_gives_empty_hypotheses_and_the_same_q():
    import math

    det, com, blind, lk = _corridor(np.array([0.0, 0.0]))
    cfg = ImputationConfig(hypotheses=3)
    robot = np.array([0.0, -3.0])
    q_open, open_h = impute(det, com, blind, lk, Calibration(), robot_pos=robot, cfg=cfg, rng=np.random.default_rng(7))
    closed = Calibration(gate_min_density=math.inf)
    q_closed, closed_h = impute(det, com, blind, lk, closed, robot_pos=robot, cfg=cfg, rng=np.random.default_rng(7))
    assert [h.h for h in closed_h] == [0, 1, 2] and all(len(h) == 0 for h in closed_h)
    np.testing.assert_array_equal(q_closed.q, q_open.q)  # q is reported either way
    _, forced = impute(det, com, blind, lk, closed, robot_pos=robot, cfg=cfg, rng=np.random.default_rng(7), gate=False)
    assert [len(h) for h in forced] == [len(h) for h in open_h]  # gate=False: the paper's always-impute


def test_update_tables_hold_every_offset_an_agent_changes():
    """The tables cover only the agent's square: read at any (dy, dx) of the grid's rows they must
    give the tie box, the body exclusion and the claim by their definitions (0 outside)."""
    import math

    from socialfg.imputation.sampling import _UpdateTables

    det, com, blind, lk = _random_scene()
    cpm = GRID.cells_per_m
    for cal in (Calibration(1.0, 0.0, label_radius_m=0.5),
                Calibration(1.0, 0.0, label_radius_m=4.0),  # a claim wider than the tie box
                Calibration(1.0, 0.0, target="kernel", kernel_sigma_m=0.5)):
        cfg = ImputationConfig(min_separation_m=0.4)
        st = build_state(det, com, blind, lk, cal, cfg=cfg)
        tab = _UpdateTables(st, lk, cal, cfg, width=GRID.shape[1])
        m = tab.m
        dy, dx = np.mgrid[-m:m + 1, -GRID.shape[1] + 1:GRID.shape[1]]
        dy, dx = dy.ravel(), dx.ravel()
        off = tab.offsets(dy.copy(), dx.copy())
        d2 = (dy**2 + dx**2).astype(float)
        assert np.array_equal(tab.exclusion[off], d2 <= (0.4 * cpm) ** 2)
        reach2 = float(np.max(np.sum(st.claim_offsets**2, axis=1)))
        if cal.target == "kernel":
            want = np.where(d2 <= reach2, np.exp(-d2 / (2 * (0.5 * cpm) ** 2)), 0.0)
        else:
            from socialfg.imputation.occupancy import disk_overlap_fraction
            want = np.where(d2 <= reach2, disk_overlap_fraction(np.sqrt(d2) / cpm, cal.label_radius_m), 0.0)
        assert np.array_equal(tab.claim[off], want)
        if cal.label_radius_m == 4.0:
            assert tab.mx > m and math.isclose(tab.mx, math.ceil(math.sqrt(reach2)))
        box = lk.centered_box(cpm, float(st.heading[1]))
        inside = np.abs(dx) <= m
        want_a = np.zeros(len(dy))
        want_a[inside] = box[1][dy[inside] + m, dx[inside] + m]
        absent, diff = tab.box(1)
        assert np.array_equal(absent[off], want_a)
        want_d = np.zeros(len(dy))
        want_d[inside] = box[2][dy[inside] + m, dx[inside] + m]
        assert np.array_equal(diff[off], want_d)
