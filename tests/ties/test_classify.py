"""Strong/absent tie classification on hand-made pairs, paper §Social Ties."""
import numpy as np
import pytest

from socialfg.config import TiesConfig
from socialfg.errors import InputError
from socialfg.ties import classify_window, dataset_ties, window_frames
from socialfg.types import Trajectories

CFG = TiesConfig()  # t_c 1 s, r_max 5 m, eps_l 0.5 m, eps_theta 45 deg, min_presence 0.8
HZ = 10.0
W = int(round(CFG.t_c_s * HZ)) + 1  # 11 rows
T = np.arange(W) / HZ


def pair(pos_a, pos_b, head_a=0.0, head_b=0.0):
    """(W, 2, 2) positions and (W, 2) headings of two agents."""
    pos = np.stack([np.broadcast_to(pos_a, (W, 2)), np.broadcast_to(pos_b, (W, 2))], axis=1).astype(float)
    hd = np.stack([np.broadcast_to(head_a, (W,)), np.broadcast_to(head_b, (W,))], axis=1).astype(float)
    return pos, hd


def walk(x0, y0, speed):
    return np.stack([x0 + speed * T, np.full(W, y0)], axis=1)


def test_side_by_side_is_strong():
    pos, hd = pair(walk(0, 0, 1.0), walk(0, 0.8, 1.0))
    tie, strong = classify_window(pos, hd, cfg=CFG)
    assert tie[0, 1] and tie[1, 0] and strong[0, 1] and strong[1, 0]
    assert not tie[0, 0] and not strong[1, 1]


def test_overtaking_is_absent():
    pos, hd = pair(walk(0, 0, 1.0), walk(-1.5, 0.8, 3.0))  # 1.5 m behind to 0.5 m ahead: d 1.70..0.80
    d = np.linalg.norm(pos[:, 1] - pos[:, 0], axis=1)
    assert d.max() - d.min() > CFG.eps_l_m
    tie, strong = classify_window(pos, hd, cfg=CFG)
    assert tie[0, 1] and not strong[0, 1]


def test_opposite_headings_are_absent():
    pos, hd = pair((0.0, 0.0), (0.0, 0.8), head_a=0.0, head_b=np.pi)
    tie, strong = classify_window(pos, hd, cfg=CFG)
    assert tie[0, 1] and not strong[0, 1]


def test_heading_rule_checked_at_every_row_and_wraps():
    pos, hd = pair((0.0, 0.0), (0.0, 0.8), head_a=np.pi - 0.1, head_b=-np.pi + 0.1)  # 0.2 rad apart
    assert classify_window(pos, hd, cfg=CFG)[1][0, 1]
    hd[3, 1] = hd[3, 0] + np.radians(60)  # one row turned away
    tie, strong = classify_window(pos, hd, cfg=CFG)
    assert tie[0, 1] and not strong[0, 1]


def test_beyond_r_max_has_no_tie():
    pos, hd = pair((0.0, 0.0), (5.5, 0.0))
    tie, strong = classify_window(pos, hd, cfg=CFG)
    assert not tie.any() and not strong.any()


def test_far_earlier_in_window_breaks_rule_1():
    cfg = TiesConfig(eps_l_m=100.0)  # isolate rule 1
    b = np.stack([np.linspace(5.5, 4.5, W), np.zeros(W)], axis=1)
    pos, hd = pair((0.0, 0.0), b)
    tie, strong = classify_window(pos, hd, cfg=cfg)
    assert tie[0, 1] and not strong[0, 1]


def test_partial_presence():
    pos, hd = pair(walk(0, 0, 1.0), walk(0, 0.8, 1.0))
    one_gap = pos.copy()
    one_gap[2, 1] = np.nan  # 10 of 11 rows >= 80 %: still strong
    assert classify_window(one_gap, hd, cfg=CFG)[1][0, 1]
    late = pos.copy()
    late[:5, 1] = np.nan  # 6 of 11 rows < 80 %: absent
    tie, strong = classify_window(late, hd, cfg=CFG)
    assert tie[0, 1] and not strong[0, 1]
    gone = pos.copy()
    gone[-1, 1] = np.nan  # not in the current frame: no tie at all
    tie, strong = classify_window(gone, hd, cfg=CFG)
    assert not tie.any() and not strong.any()


def test_distance_jump_while_absent_is_ignored_but_range_counts():
    pos, hd = pair(walk(0, 0, 1.0), walk(0, 0.8, 1.0))
    pos[1, 1] = [10.0, 10.0]  # a wild row ...
    pos[1, 0] = np.nan  # ... where agent 0 is absent does not count
    assert classify_window(pos, hd, cfg=CFG)[1][0, 1]


def test_three_agents_symmetric_and_strong_implies_tie():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 6, (W, 8, 2)) + np.linspace(0, 0.2, W)[:, None, None]
    pos[rng.random((W, 8)) < 0.1] = np.nan
    hd = rng.uniform(-np.pi, np.pi, (W, 8))
    tie, strong = classify_window(pos, hd, cfg=TiesConfig(eps_l_m=10.0, eps_theta_deg=180.0))
    assert (tie == tie.T).all() and (strong == strong.T).all()
    assert not np.diag(tie).any() and not (strong & ~tie).any()


def side_by_side_table(n_frames=31, step=1, fps=10.0):
    frame = np.repeat(np.arange(n_frames) * step, 2)
    aid = np.tile([1, 2], n_frames)
    t = frame / fps
    pos = np.stack([t, np.where(aid == 1, 0.0, 0.8)], axis=1)  # walking +x at 1 m/s, 2 on 1's left
    vel = np.tile([1.0, 0.0], (len(frame), 1))
    return Trajectories(frame, t, aid, pos, vel, fps, "side-by-side")


def test_window_frames_from_frame_spacing():
    assert window_frames(side_by_side_table(), cfg=CFG) == (1, 11)
    assert window_frames(side_by_side_table(step=6, fps=25.0), cfg=CFG) == (6, 5)  # round(25/6) + 1


def test_dataset_ties_side_by_side():
    delta, strong, _ = dataset_ties(side_by_side_table(), cfg=CFG)
    # 31 frames x 2 ordered pairs; the window (11 rows, 9 needed) is full enough from frame 8 on.
    assert delta.shape == (62, 2) and strong.sum() == 2 * (31 - 8)
    left = delta[:, 1] > 0
    np.testing.assert_allclose(delta[left], np.tile([0.0, 0.8], (31, 1)), atol=1e-12)  # 2 on 1's left
    np.testing.assert_allclose(delta[~left], np.tile([0.0, -0.8], (31, 1)), atol=1e-12)


def test_dataset_ties_frame_stride_and_errors():
    delta, strong, _ = dataset_ties(side_by_side_table(), cfg=CFG, frame_stride=10)
    assert len(delta) == 2 * 4  # frames 0, 10, 20, 30
    with pytest.raises(InputError):
        dataset_ties(side_by_side_table(), cfg=CFG, frame_stride=0)


@pytest.mark.parametrize("gap, n_strong", [(3, 2 * 12), (2, 2 * (12 + 9))], ids=["gap3", "gap2"])
def test_dataset_ties_missing_frames_count_as_absence(gap, n_strong):
    tr = side_by_side_table()
    keep = ~((tr.frame >= 20) & (tr.frame < 20 + gap) & (tr.agent_id == 2))  # agent 2 unseen
    delta, strong, _ = dataset_ties(tr.select(keep), cfg=CFG)
    assert len(delta) == 62 - 2 * gap
    # Strong on frames 8..19; afterwards a window holding all `gap` missing rows has 11 - gap
    # present rows: 8 < 9 needed (absent up to frame 30), 9 >= 9 (strong again from frame 20 + gap).
    assert strong.sum() == n_strong


def _standing_table(walker_vel=(0.0, 0.0), n_frames=31, fps=10.0):
    """Agent 1 stands at the origin; agent 2 stands (or walks at ``walker_vel``) from (0, 0.8)."""
    frame = np.repeat(np.arange(n_frames), 2)
    aid = np.tile([1, 2], n_frames)
    t = frame / fps
    v2 = np.asarray(walker_vel, dtype=np.float64)
    pos = np.where((aid == 1)[:, None], 0.0, [0.0, 0.8] + t[:, None] * v2)
    vel = np.where((aid == 1)[:, None], 0.0, np.broadcast_to(v2, (len(frame), 2)))
    return Trajectories(frame, t, aid, pos, vel, fps, "standing")


def test_dataset_ties_of_people_who_never_move_are_direction_free():
    """Two people standing 0.8 m apart: strong (both without heading), direction-free, vector (0.8, 0)."""
    delta, strong, directed = dataset_ties(_standing_table(), cfg=CFG)
    assert len(delta) == 62 and strong.sum() == 2 * (31 - 8) and not directed.any()
    np.testing.assert_allclose(delta, np.tile([0.8, 0.0], (62, 1)), atol=1e-12)


def test_a_stander_and_a_walker_fail_rule_three_in_any_direction():
    """The walker drifts 0.2 m over the window (rules 1-2 hold); rule 3 fails for every direction
    of walk, and only the walker's ties are directed."""
    for ang in (0.0, np.pi / 2, 2.0):
        v = 0.2 * np.array([np.cos(ang), np.sin(ang)])  # 0.2 m/s: 0.2 m per 1 s window < eps_l
        tr = _standing_table(walker_vel=v, n_frames=12)
        delta, strong, directed = dataset_ties(tr, cfg=CFG)
        assert not strong.any(), ang
        first = np.tile([1, 2], 12)  # i of each (i, j) row: frames in order, pairs (1, 2) then (2, 1)
        np.testing.assert_array_equal(directed, first == 2)
