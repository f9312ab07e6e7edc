"""Mahalanobis distance (eq:mahalanobis) and soft-kNN territories, paper §Communities."""
import numpy as np
import pytest

from socialfg.config import CommunityConfig
from socialfg.errors import ShapeError
from socialfg.ties import build_communities, community_of, mahalanobis_sq, territory
from socialfg.types import Communities, GridSpec

CFG = CommunityConfig()  # alpha 0.2, beta 0.1, knn_k 3


@pytest.mark.parametrize(
    "x, vel, expected",
    [
        ((1.0, 0.0), (1.0, 0.0), 1.0 / 0.3),  # along v: eigenvalue 0.2 * 1 + 0.1
        ((0.0, 1.0), (1.0, 0.0), 1.0 / 0.1),  # across v: eigenvalue 0.1
        ((0.0, 1.0), (0.0, 2.0), 1.0 / 0.5),  # along v, speed 2
        ((1.0, 0.0), (0.0, 0.0), 1.0 / 0.1),  # still: Sigma = beta I
        ((-1.0, 0.0), (1.0, 0.0), 1.0 / 0.3),  # behind counts as along
    ],
    ids=["along", "across", "along-fast", "still", "behind"],
)
def test_mahalanobis_known_values(x, vel, expected):
    d = mahalanobis_sq(np.array(x), np.zeros(2), np.array(vel), alpha=CFG.alpha, beta=CFG.beta)
    assert d == pytest.approx(expected)


def test_mahalanobis_matches_explicit_sigma():
    rng = np.random.default_rng(0)
    v = np.array([0.6, -1.1])
    u = v / np.linalg.norm(v)
    n = np.array([-u[1], u[0]])
    sigma = (CFG.alpha * np.linalg.norm(v) + CFG.beta) * np.outer(u, u) + CFG.beta * np.outer(n, n)
    x, y = rng.normal(size=(4, 5, 2)), np.array([0.3, -0.2])
    d = x - y
    expected = np.einsum("...i,ij,...j->...", d, np.linalg.inv(sigma), d)
    got = mahalanobis_sq(x, y, v, alpha=CFG.alpha, beta=CFG.beta)
    assert got.shape == (4, 5)
    np.testing.assert_allclose(got, expected)
    with pytest.raises(ShapeError):
        mahalanobis_sq(x, np.zeros(3), v, alpha=CFG.alpha, beta=CFG.beta)


def two_groups():
    pos = np.array([[-3.0, -0.5], [-3.0, 0.0], [-3.0, 0.5], [3.0, -0.5], [3.0, 0.0], [3.0, 0.5]])
    vel = np.array([[1.0, 0.0]] * 3 + [[-1.0, 0.0]] * 3)
    return pos, vel, np.array([0, 0, 0, 1, 1, 1])


def test_territory_two_groups_left_and_right():
    pos, vel, labels = two_groups()
    grid = GridSpec.around(np.zeros(2), half_size_m=4.0, cells_per_m=8.0)
    phi = territory(pos, vel, labels, 2, grid, cfg=CFG)
    assert phi.shape == (2, 64, 64)
    np.testing.assert_allclose(phi.sum(axis=0), 1.0)
    left = grid.to_index(np.array([[-3.2, 0.1]]))
    right = grid.to_index(np.array([[2.9, -0.3]]))
    assert phi[0, left[0][0], left[1][0]] == 1.0 and phi[1, right[0][0], right[1][0]] == 1.0
    lab = community_of(phi)
    assert lab.shape == (64, 64) and lab[:, :20].max() == 0 and lab[:, -20:].min() == 1


def test_territory_matches_brute_force():
    rng = np.random.default_rng(3)
    pos, vel = rng.uniform(-3, 3, (9, 2)), rng.normal(0, 1, (9, 2))
    vel[0] = 0.0
    labels = np.array([0, 1, 2, 0, 1, 2, 0, 1, 3])
    grid = GridSpec(np.array([-3.0, -2.0]), 4.0, (12, 17))
    phi = territory(pos, vel, labels, 4, grid, cfg=CFG)
    c = grid.centers()
    d = np.stack([mahalanobis_sq(c, pos[i], vel[i], alpha=CFG.alpha, beta=CFG.beta) for i in range(9)])
    nearest = np.argsort(d, axis=0)[:3]
    expected = np.stack([(labels[nearest] == k).mean(axis=0) for k in range(4)])
    np.testing.assert_allclose(phi, expected)


def test_territory_fewer_agents_than_k_and_empty():
    grid = GridSpec.around(np.zeros(2), half_size_m=1.0, cells_per_m=4.0)
    phi = territory(np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros((2, 2)), np.array([0, 1]), 2, grid, cfg=CFG)
    np.testing.assert_allclose(phi, 0.5)  # both agents vote everywhere
    empty = territory(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64), 0, grid, cfg=CFG)
    assert empty.shape == (0, 8, 8)
    assert (community_of(empty) == -1).all()
    with pytest.raises(ShapeError):
        territory(np.zeros((2, 2)), np.zeros((2, 2)), np.array([0, 2]), 2, grid, cfg=CFG)


def test_build_communities():
    pos, vel, _ = two_groups()
    strong = np.zeros((6, 6), bool)
    strong[0, 1] = strong[1, 2] = strong[3, 4] = strong[4, 5] = True
    grid = GridSpec.around(np.zeros(2), half_size_m=4.0, cells_per_m=8.0)
    com = build_communities(pos, vel, strong, grid, cfg=CFG)
    assert isinstance(com, Communities) and com.k == 2
    np.testing.assert_array_equal(com.labels, [0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(com.velocity, [[1.0, 0.0], [-1.0, 0.0]])


def test_compiled_knn_vote_equals_numpy_on_recorded_frames():
    """The numba kNN vote gives the numpy path's territories, cell for cell, on dense HERMES frames
    (and on a hand-made scene with agents at equal distances from some cells)."""
    from pathlib import Path

    from socialfg._jit import HAVE_NUMBA
    from socialfg.config import load_config
    from socialfg.data import evaluation_part, load_scene
    from socialfg.evaluation.bench import dense_frames
    from socialfg.simulation import robot_frames
    from socialfg.ties import find_communities
    from socialfg.ties.territory import territory

    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    raw = Path(__file__).resolve().parents[2] / "data" / "raw"
    cfg = load_config(None, {})
    scene = load_scene(raw / "HERMES/Corridor-1D/uo-180-180-180.txt", cfg=cfg.data)
    test = evaluation_part(scene.trajectories, cfg.data)
    dense = dense_frames(test, min_people=30, radius_m=8.0, ids=np.unique(test.agent_id)[:30])
    rid, frames = max(dense.items(), key=lambda kv: len(kv[1]))
    n = 0
    for o in robot_frames(scene.trajectories, scene.obstacles, rid, cfg=cfg, rng=np.random.default_rng(0),
                          frame_filter=frames[:4]):
        d = o.detections
        labels, vel = find_communities(o.strong, d.vel)
        a = territory(d.pos, d.vel, labels, len(vel), o.blind.grid, cfg=cfg.communities)
        b = territory(d.pos, d.vel, labels, len(vel), o.blind.grid, cfg=cfg.communities, compiled=False)
        np.testing.assert_array_equal(a, b)
        n += len(d)
    assert n > 60
    # a symmetric hand-made scene: two still agents of different communities, far from the rest
    grid = GridSpec.around(np.zeros(2), half_size_m=2.0, cells_per_m=4.0)
    pos = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.5], [0.0, -1.5]])
    vel = np.zeros((4, 2))
    lab = np.array([0, 1, 0, 1])
    from socialfg.config import CommunityConfig

    c = CommunityConfig(knn_k=2)
    a = territory(pos, vel, lab, 2, grid, cfg=c)
    b = territory(pos, vel, lab, 2, grid, cfg=c, compiled=False)
    np.testing.assert_array_equal(a, b)  # ties at the boundary shared the same way (was: up to one vote apart)
    np.testing.assert_allclose(a.sum(axis=0), 1.0)


@pytest.mark.parametrize("compiled", [True, False], ids=["numba", "numpy"])
def test_a_tie_at_the_kth_distance_is_shared_whatever_the_listing_order(compiled):
    """Cell centre c = (3/32, 3/32) m: two agents of community 0 a quarter metre above and below it,
    the 3rd nearest place (knn_k = 3) tied between an agent of community 1 one metre to its right and
    one of community 2 one metre to its left (all still: Sigma = beta I, the float32 distances equal).
    The tied agents share the last vote, phi = (2/3, 1/6, 1/6), in every one of the 24 listing
    orders (it went to the agent listed first: 1/3 to community 1 or to 2)."""
    from itertools import permutations

    grid = GridSpec(np.zeros(2), 16.0, (4, 4))  # cell (1, 1) has centre c
    c = np.array([1.5 / 16, 1.5 / 16])
    pos = c + np.array([[0.0, 0.25], [0.0, -0.25], [1.0, 0.0], [-1.0, 0.0]])
    lab = np.array([0, 0, 1, 2])
    for perm in permutations(range(4)):
        perm = list(perm)
        phi = territory(pos[perm], np.zeros((4, 2)), lab[perm], 3, grid, cfg=CFG, compiled=compiled)
        np.testing.assert_allclose(phi[:, 1, 1], [2 / 3, 1 / 6, 1 / 6], rtol=0, atol=1e-15)
        if perm == [0, 1, 2, 3]:
            first = phi
        np.testing.assert_array_equal(phi, first)


@pytest.mark.parametrize("compiled", [True, False], ids=["numba", "numpy"])
def test_territory_on_chosen_cells_is_the_full_grid_vote_there_and_zero_elsewhere(compiled):
    rng = np.random.default_rng(4)
    grid = GridSpec.around(np.zeros(2), half_size_m=6.0, cells_per_m=8.0)
    pos = rng.uniform(-5, 5, (25, 2))
    vel = rng.normal(size=(25, 2))
    vel[:3] = 0.0  # still agents: Sigma = beta I
    lab = np.arange(25) % 4
    full = territory(pos, vel, lab, 4, grid, cfg=CFG, compiled=compiled)
    mask = rng.random(grid.shape) < 0.07
    part = territory(pos, vel, lab, 4, grid, cfg=CFG, compiled=compiled, cells=mask)
    assert np.array_equal(part[:, mask], full[:, mask]) and np.all(part[:, ~mask] == 0.0)
    np.testing.assert_allclose(part[:, mask].sum(axis=0), 1.0)
    comm = build_communities(pos, vel, np.zeros((25, 25), bool), grid, cfg=CFG, cells=mask)
    assert comm.territory.shape == (comm.k, *grid.shape) and np.all(comm.territory[:, ~mask] == 0.0)
    with pytest.raises(ShapeError):
        territory(pos, vel, lab, 4, grid, cfg=CFG, cells=mask[:-1])
