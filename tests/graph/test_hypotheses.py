"""Method fg: a hidden partner with a strong tie is pulled to the right offset by the graph."""
import numpy as np

from socialfg.config import GraphConfig
from socialfg.factors import OcclusionSurface, TieSurface
from socialfg.graph.build import TieSurfaces, virtual_graph
from socialfg.graph.hypotheses import refine_frame
from socialfg.graph.solve import levenberg_marquardt
from socialfg.types import BlindSpotGrid, Detections, GridSpec, Hypothesis, TieModel

R_EDGES = np.arange(0.0, 5.0001, 0.25)
T_EDGES = np.linspace(-np.pi, np.pi, 37)


def _partner_model() -> TieModel:
    """Strong ties: the partner stands 1 m straight behind (delta = (-1, 0)); absent: uniform."""
    area = TieModel(R_EDGES, T_EDGES, np.ones((20, 36)), np.ones((20, 36))).bin_areas()
    mass = np.full((20, 36), 1e-3)
    mass[np.ix_([3, 4], [0, 35])] = 1.0  # r in [0.75, 1.25), theta near +-180 deg
    mass /= mass.sum()
    uniform = np.full((20, 36), 1.0 / (np.pi * 25.0))
    return TieModel(R_EDGES, T_EDGES, mass / area, uniform)


def _surfaces():
    m = _partner_model()
    return TieSurfaces(TieSurface(m, "strong"), TieSurface(m, "absent"))


def test_hidden_partner_recovered_at_the_strong_tie_offset():
    grid = GridSpec.around(np.zeros(2), half_size_m=4.0, cells_per_m=8.0)
    c = grid.centers()
    unseen = c[..., 0] < -0.3  # everything behind the tracked agent is a blind spot
    blind = BlindSpotGrid(grid, unseen.astype(float), ~unseen)
    g, v, ukeys = virtual_graph(np.array([7]), np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([0]),
                                np.array([[-1.6, 0.35]]), np.array([0]), _surfaces(), OcclusionSurface(blind),
                                n_neighbours=3, r_max_m=5.0, occlusion_sigma_m=0.1)
    res = levenberg_marquardt(g, v, cfg=GraphConfig(lm_max_iter=50, lm_tol=1e-9))
    u = np.asarray(res.values.atPoint2(ukeys[0]))
    assert np.linalg.norm(u - [-1.0, 0.0]) < 0.2, u
    assert res.error < g.error(v)


def test_refine_frame_ranks_hypotheses_and_keeps_tracks():
    grid = GridSpec.around(np.zeros(2), half_size_m=4.0, cells_per_m=8.0)
    c = grid.centers()
    unseen = c[..., 0] < -0.3
    blind = BlindSpotGrid(grid, unseen.astype(float), ~unseen)
    hist = [Detections(0.1 * k, [[0.1 * k - 0.5, 0.0]], [[1.0, 0.0]], [np.eye(2) * 0.01], [1.0], [7]) for k in range(6)]
    good = Hypothesis(0, [[-0.6, 0.1]], [[1.0, 0.0]], [0], [np.eye(2) * 0.01])
    bad = Hypothesis(1, [[-2.6, 1.8]], [[1.0, 0.0]], [0], [np.eye(2) * 0.01])
    ref = refine_frame(hist, np.zeros((1, 1), bool), np.array([0]), [bad, good], _surfaces(), blind,
                       cfg=GraphConfig(), r_max_m=5.0)
    assert [h.h for h in ref.hypotheses] == [0, 1]  # ranked by final error
    assert ref.hypotheses[0].error <= ref.hypotheses[1].error
    np.testing.assert_allclose(ref.agent_pos, [[0.0, 0.0]], atol=0.05)
    assert ref.hypotheses[0].cov.shape == (1, 2, 2) and np.all(np.linalg.eigvalsh(ref.hypotheses[0].cov) > 0)
