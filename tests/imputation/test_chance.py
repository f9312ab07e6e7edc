"""Method ``uniform``: Algorithm 1's counts at chance positions (socialfg.imputation.chance)."""
from pathlib import Path

import numpy as np
import pytest

from socialfg.errors import ShapeError
from socialfg.imputation.chance import allowed_cells, uniform_placement
from socialfg.types import GridSpec, OccupancyGrid

GRID = GridSpec.around(np.zeros(2), half_size_m=4, cells_per_m=4)
ROOT = Path(__file__).resolve().parents[2]


def _q_on(cells_yx, value=0.3) -> OccupancyGrid:
    q = np.zeros(GRID.shape)
    for iy, ix in cells_yx:
        q[iy, ix] = value
    return OccupancyGrid(GRID, q)


def _cell_of(pos) -> tuple[int, int]:
    ix, iy = np.floor((np.asarray(pos) - GRID.origin) * GRID.cells_per_m).astype(int)
    return int(iy), int(ix)


def test_allowed_cells_are_the_support_of_q_within_r_nav():
    far = (0, 0)  # a corner cell, about 5.5 m from the centre
    near = [(16, 16), (16, 18), (20, 20)]
    q = _q_on(near + [far])
    cells = allowed_cells(q, robot_pos=np.zeros(2), r_nav_m=3.0)
    w = GRID.shape[1]
    assert sorted(cells.tolist()) == sorted(iy * w + ix for iy, ix in near)


def test_agents_sit_on_allowed_cells_apart_and_the_count_is_kept():
    support = [(iy, ix) for iy in range(10, 22) for ix in range(10, 22)]  # a 3 m square
    q = _q_on(support)
    hyps = uniform_placement(q, [0, 3, 7], robot_pos=np.zeros(2), r_nav_m=8.0, min_separation_m=0.4,
                             sensor_sigma_m=0.1, rng=np.random.default_rng(1))
    assert [len(h) for h in hyps] == [0, 3, 7]
    assert [h.h for h in hyps] == [0, 1, 2]
    for h in hyps:
        assert all(_cell_of(p) in support for p in h.pos)
        d = np.hypot(*(h.pos[:, None] - h.pos[None]).transpose(2, 0, 1))
        assert np.all(d[~np.eye(len(h), dtype=bool)] > 0.4)
        assert np.allclose(h.vel, 0) and np.allclose(h.cov, 0.01 * np.eye(2))


def test_fewer_agents_when_the_exclusion_leaves_no_cell():
    q = _q_on([(16, 16), (16, 17)])  # two neighbouring cells, 0.25 m apart
    (h,) = uniform_placement(q, [3], robot_pos=np.zeros(2), r_nav_m=8.0, min_separation_m=0.4,
                             sensor_sigma_m=0.1, rng=np.random.default_rng(0))
    assert len(h) == 1


def test_every_allowed_cell_is_equally_likely_whatever_q_says():
    cells = [(16, 16), (16, 20), (20, 16), (20, 20)]
    q = np.zeros(GRID.shape)
    for (iy, ix), v in zip(cells, [0.9, 0.01, 0.01, 0.01]):  # q would favour the first cell 30:1
        q[iy, ix] = v
    hyps = uniform_placement(OccupancyGrid(GRID, q), [1] * 4000, robot_pos=np.zeros(2), r_nav_m=8.0,
                             min_separation_m=0.4, sensor_sigma_m=0.1, rng=np.random.default_rng(5))
    counts = {c: 0 for c in cells}
    for h in hyps:
        counts[_cell_of(h.pos[0])] += 1
    share = np.array(list(counts.values())) / 4000
    assert np.all(np.abs(share - 0.25) < 0.03), share  # 4.5 standard errors


def test_same_seed_same_draws_and_negative_counts_refused():
    q = _q_on([(iy, ix) for iy in range(10, 22) for ix in range(10, 22)])
    kw = dict(robot_pos=np.zeros(2), r_nav_m=8.0, min_separation_m=0.4, sensor_sigma_m=0.1)
    a = uniform_placement(q, [4, 4], rng=np.random.default_rng(9), **kw)
    b = uniform_placement(q, [4, 4], rng=np.random.default_rng(9), **kw)
    assert all(np.array_equal(x.pos, y.pos) for x, y in zip(a, b))
    assert not np.array_equal(a[0].pos, a[1].pos)
    with pytest.raises(ShapeError, match="counts"):
        uniform_placement(q, [-1], rng=np.random.default_rng(0), **kw)


@pytest.mark.slow
def test_uniform_in_evaluate_keeps_ties_counts_and_leaves_the_other_methods_unchanged():
    from socialfg.config import load_config
    from socialfg.data import load_scene
    from socialfg.evaluation import runner

    cfg = load_config(None, {"evaluation.max_frames": 3, "imputation.hypotheses": 3, "imputation.gate": False,
                             "seed": 2})
    scene = load_scene(ROOT / "data/raw/HERMES/Corridor-1D/uo-180-180-180.txt", cfg=cfg.data)
    with_u = runner.evaluate(scene, cfg=cfg, methods=("vanilla", "ties", "uniform"), n_robots=1)
    without = runner.evaluate(scene, cfg=cfg, methods=("vanilla", "ties"), n_robots=1, model=with_u.model)
    key = lambda r: (r["robot"], r["frame"], r["method"], r["h"])  # noqa: E731
    base = {key(r): r for r in without.rows}
    ties = {key(r): r for r in with_u.rows if r["method"] == "ties"}
    assert all(base[k]["mse"] == r["mse"] and base[k]["n_virtual"] == r["n_virtual"] for k, r in ties.items())
    uni = [r for r in with_u.rows if r["method"] == "uniform"]
    assert len(uni) == len(ties) and sum(r["n_virtual"] for r in uni) > 0
    for r in uni:
        assert r["n_virtual"] <= ties[(r["robot"], r["frame"], "ties", r["h"])]["n_virtual"]
    assert sum(r["n_virtual"] for r in uni) >= 0.9 * sum(r["n_virtual"] for r in ties.values())
    assert "uniform" in with_u.summary["methods"]
