"""Tests of socialfg.plotting on tiny hand-made scenes (Agg, no pyplot, no files outside tmp)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imread

from socialfg.errors import InputError, ShapeError
from socialfg.plotting import (
    OCCLUSION_CLASSES,
    can_write_gif,
    grid_extent,
    plot_hypothesis,
    plot_kde,
    plot_mse_per_robot,
    plot_mse_table,
    plot_occlusion_bars,
    plot_occupancy,
    plot_robot_view,
    plot_tie_histogram,
    plot_tie_model,
    save_figure,
    write_gif,
    write_report_figure,
)
from socialfg.types import (
    BlindSpotGrid,
    Detections,
    GridSpec,
    Hypothesis,
    Obstacles,
    OccupancyGrid,
    Scan,
    TieModel,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _n_artists(ax: Axes) -> int:
    return len(ax.collections) + len(ax.lines) + len(ax.images) + len(ax.patches)


@pytest.fixture
def scene():
    """A robot at (0, 0) facing +x on a 64 x 64 grid at 8 cells/m, three people, one wall."""
    rng = np.random.default_rng(0)
    grid = GridSpec(np.array([-4.0, -4.0]), 8.0, (64, 64))
    angles = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    ranges = np.full(720, np.inf)
    ranges[::2] = rng.uniform(0.5, 3.5, 360)
    scan = Scan(1.5, np.array([0.0, 0.0, 0.3]), angles, ranges, np.full(720, -1, dtype=np.int64))
    p_unseen = np.zeros(grid.shape)
    p_unseen[40:, 40:] = 1.0
    p_unseen[:10, :] = 0.5
    blind = BlindSpotGrid(grid, p_unseen, p_unseen == 0.0)
    gt_pos = np.array([[1.0, 0.5], [2.0, -1.0], [-1.5, 2.0], [2.5, 2.5], [3.0, 3.0]])
    gt_visible = np.array([True, True, True, False, False])
    det_pos = gt_pos[:3] + 0.05
    dets = Detections(1.5, det_pos, np.zeros((3, 2)), np.tile(np.eye(2) * 0.01, (3, 1, 1)),
                      np.ones(3), np.arange(3, dtype=np.int64))
    centers = grid.centers()
    q = 0.8 * np.exp(-np.sum((centers - np.array([2.7, 2.7])) ** 2, axis=-1) / (2 * 0.4**2))
    occ = OccupancyGrid(grid, q)
    hyps = [Hypothesis(h, np.array([[2.6, 2.4], [3.1, 2.9]]) + 0.1 * h, np.zeros((2, 2)),
                       np.zeros(2, dtype=np.int64), np.tile(np.eye(2) * 0.01, (2, 1, 1)), 0.1 * h)
            for h in range(2)]
    walls = Obstacles(np.array([[[-4.0, -3.5], [4.0, -3.5]], [[-3.5, -4.0], [-3.5, 4.0]]]))
    return dict(grid=grid, scan=scan, blind=blind, gt_pos=gt_pos, gt_visible=gt_visible,
                dets=dets, occ=occ, hyps=hyps, walls=walls)


@pytest.fixture
def tie_model():
    rng = np.random.default_rng(1)
    r_edges = np.linspace(0.0, 3.0, 7)
    theta_edges = np.linspace(-np.pi, np.pi, 13)
    return TieModel(r_edges, theta_edges, rng.uniform(0.1, 1.0, (6, 12)),
                    rng.uniform(0.1, 1.0, (6, 12)), 1.0, 100, 400)


def _fig() -> Figure:
    fig = Figure(figsize=(5, 4), dpi=60)
    FigureCanvasAgg(fig)
    return fig


def test_grid_extent_is_lower_left_origin_columns_along_x():
    grid = GridSpec(np.array([1.0, -2.0]), 8.0, (16, 32))  # H = 16 rows (y), W = 32 columns (x)
    assert grid_extent(grid) == (1.0, 5.0, -2.0, 0.0)


def test_robot_view_draws_everything_and_sets_window(scene):
    ax = _fig().add_subplot()
    out = plot_robot_view(ax, scan=scene["scan"], blind=scene["blind"], gt_pos=scene["gt_pos"],
                          gt_visible=scene["gt_visible"], detections=scene["dets"],
                          obstacles=scene["walls"], max_rays_drawn=100)
    assert out is ax
    assert len(ax.images) == 1 and _n_artists(ax) > 5
    assert ax.get_xlim() == pytest.approx((-4.0, 4.0)) and ax.get_ylim() == pytest.approx((-4.0, 4.0))
    assert ax.get_legend() is not None
    rays = [c for c in ax.collections if c.get_linewidths()[0] == pytest.approx(0.4)]
    assert len(rays) == 1 and len(rays[0].get_segments()) <= 100
    ax.figure.canvas.draw()


def test_robot_view_without_optional_inputs(scene):
    ax = _fig().add_subplot()
    plot_robot_view(ax, scan=scene["scan"], blind=None, gt_pos=np.zeros((0, 2)),
                    gt_visible=np.zeros(0, bool), detections=None, obstacles=None)
    assert _n_artists(ax) > 0 and len(ax.images) == 0
    ax.figure.canvas.draw()


def test_robot_view_rejects_mismatched_visibility(scene):
    ax = _fig().add_subplot()
    with pytest.raises(ShapeError, match="gt_visible"):
        plot_robot_view(ax, scan=scene["scan"], blind=scene["blind"], gt_pos=scene["gt_pos"],
                        gt_visible=np.ones(2, bool), detections=None, obstacles=None)


def test_occupancy_and_kde(scene):
    fig = _fig()
    ax1, ax2 = fig.subplots(1, 2)
    assert plot_occupancy(ax1, scene["occ"], vmax=1.0) is ax1
    assert len(ax1.images) == 1 and len(fig.axes) == 3  # + colour bar
    assert plot_kde(ax2, scene["occ"].q, scene["grid"], title="KDE", colorbar=False) is ax2
    assert len(ax2.images) == 1 and ax2.get_title() == "KDE"
    with pytest.raises(ShapeError, match="pi"):
        plot_kde(ax2, np.zeros((3, 3)), scene["grid"], title="bad")
    fig.canvas.draw()


def test_hypothesis(scene):
    ax = _fig().add_subplot()
    out = plot_hypothesis(ax, scene["hyps"][1], gt_pos=scene["gt_pos"],
                          gt_hidden=~scene["gt_visible"], detections=scene["dets"],
                          grid=scene["grid"], obstacles=scene["walls"], robot_pos=np.zeros(2))
    assert out is ax and _n_artists(ax) > 0
    assert "hypothesis 1" in ax.get_title()
    ax.figure.canvas.draw()


def test_tie_histogram_is_polar_with_forward_up(tie_model):
    ax = _fig().add_subplot(projection="polar")
    out = plot_tie_histogram(ax, tie_model.strong, tie_model.r_edges, tie_model.theta_edges,
                             title="strong")
    assert out is ax and len(ax.collections) == 1
    assert ax.get_theta_offset() == pytest.approx(np.pi / 2)
    with pytest.raises(InputError, match="polar"):
        plot_tie_histogram(_fig().add_subplot(), tie_model.strong, tie_model.r_edges,
                           tie_model.theta_edges, title="x")
    with pytest.raises(ShapeError):
        plot_tie_histogram(ax, tie_model.strong[:, :3], tie_model.r_edges, tie_model.theta_edges,
                           title="x")


def test_tie_model_two_panels_with_entropies(tie_model):
    fig = _fig()
    assert plot_tie_model(fig, tie_model, title="ETH", entropies={"strong": 0.61, "absent": 0.93}) is fig
    polar = [a for a in fig.axes if a.name == "polar"]
    assert len(polar) == 2
    assert "0.610" in polar[0].get_title() and "0.930" in polar[1].get_title()
    fig.canvas.draw()


def test_occlusion_bars():
    ax = _fig().add_subplot()
    classes = {"ETH": dict(zip(OCCLUSION_CLASSES, (0.6, 0.2, 0.1, 0.1))),
               "Zara": dict(zip(OCCLUSION_CLASSES, (0.5, 0.2, 0.2, 0.1)))}
    assert plot_occlusion_bars(ax, classes) is ax
    assert len(ax.patches) == 8
    with pytest.raises(InputError, match="fully_occluded"):
        plot_occlusion_bars(ax, {"bad": {"fully_visible": 1.0, "partially_occluded": 0.0,
                                         "largely_occluded": 0.0}})


def test_mse_per_robot_sorted_by_density():
    ax = _fig().add_subplot()
    rows = [dict(robot=r, density=d, method=m, mse=mse)
            for r, d in ((7, 0.9), (3, 0.1), (5, 0.5))
            for m, mse in (("detections", 2 * d), ("imputed", d))]
    assert plot_mse_per_robot(ax, rows) is ax
    assert len(ax.lines) == 2
    # x = rank by density, so each method's MSE (monotone in density here) rises along x.
    for line in ax.lines:
        assert list(line.get_xdata()) == [0, 1, 2]
        assert np.all(np.diff(line.get_ydata()) > 0)
    with pytest.raises(InputError, match="mse"):
        plot_mse_per_robot(ax, [dict(robot=1, density=0.1, method="a")])


def test_mse_table():
    ax = _fig().add_subplot()
    table = {"detections": {"mse": 0.012, "recall": 0.4}, "imputed": {"mse": 0.008}}
    assert plot_mse_table(ax, table) is ax
    assert not ax.axison and len(ax.tables) == 1
    texts = [c.get_text().get_text() for c in ax.tables[0].get_celld().values()]
    assert "0.012" in texts and "–" in texts


def test_write_report_figure(scene, tmp_path):
    out = write_report_figure(
        tmp_path / "sub" / "report.png", scan=scene["scan"], blind=scene["blind"],
        gt_pos=scene["gt_pos"], gt_visible=scene["gt_visible"], detections=scene["dets"],
        occ=scene["occ"], hypotheses=scene["hyps"], gt_hidden=~scene["gt_visible"],
        obstacles=scene["walls"], robot_pos=np.zeros(2),
        mse_table={"imputed": {"mse": 0.01}}, title="frame 12", dpi=60)
    assert out == tmp_path / "sub" / "report.png"
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC
    img = imread(out)
    assert img.shape[1] > 800 and img.shape[0] > 500
    assert sorted(p.name for p in out.parent.iterdir()) == ["report.png"]


def test_save_figure_is_atomic_and_cleans_up(tmp_path):
    fig = _fig()
    fig.add_subplot().plot([0, 1], [1, 0])
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    assert save_figure(fig, target) == target
    assert target.read_bytes()[:8] == PNG_MAGIC
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]

    class Boom(RuntimeError):
        pass

    def fail(*args, **kwargs):
        raise Boom("disk full")

    fig.savefig = fail  # a save that dies half-way must leave the old file and no temp file
    with pytest.raises(Boom):
        save_figure(fig, target)
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]
    assert target.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.skipif(not can_write_gif(), reason="Pillow not installed")
def test_write_gif_from_arrays_and_callables(tmp_path):
    arrays = [np.full((20, 30, 3), v, dtype=np.uint8) for v in (0, 128, 255)]
    out = write_gif(arrays, tmp_path / "a.gif", fps=4)
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")

    def make(k):
        def frame() -> Figure:
            fig = Figure(figsize=(2, 2))
            fig.add_subplot().plot([0, k], [0, 1])
            return fig
        return frame

    out2 = write_gif([make(1), make(2)], tmp_path / "b.gif", fps=2, dpi=40)
    from PIL import Image
    with Image.open(out2) as im:
        assert im.size == (80, 80) and im.n_frames == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "b.gif"]
    with pytest.raises(ShapeError):
        write_gif([arrays[0], np.zeros((5, 5, 3), np.uint8)], tmp_path / "c.gif")
    with pytest.raises(InputError):
        write_gif([], tmp_path / "d.gif")


def test_importing_and_drawing_never_loads_pyplot(tmp_path):
    """A fresh interpreter draws and saves a report without matplotlib.pyplot ever being imported."""
    code = (
        "import sys, numpy as np\n"
        "from socialfg.plotting import new_figure, plot_mse_table, save_figure\n"
        "fig = new_figure(figsize=(2, 2))\n"
        "plot_mse_table(fig.add_subplot(), {'a': {'mse': 1.0}})\n"
        f"save_figure(fig, {str(tmp_path / 't.png')!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "t.png").read_bytes()[:8] == PNG_MAGIC
