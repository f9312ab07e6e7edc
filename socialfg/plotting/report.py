"""Result figures (occlusion severity, MSE per robot, metric tables) and atomic file writers.

Figures are built from :class:`matplotlib.figure.Figure` with a ``FigureCanvasAgg`` attached,
never through ``pyplot``: no global figure registry, no dependence on the chosen backend.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from socialfg.atomic import atomic_path
from socialfg.errors import InputError, ShapeError, SocialfgError
from socialfg.plotting.occupancy import plot_hypothesis, plot_occupancy
from socialfg.plotting.scene import plot_robot_view
from socialfg.types import BlindSpotGrid, Detections, Hypothesis, Obstacles, OccupancyGrid, Scan

log = logging.getLogger(__name__)

#: The paper's four occlusion classes (Fig. occlusion-severity), in drawing order.
OCCLUSION_CLASSES: tuple[str, ...] = ("fully_visible", "partially_occluded", "largely_occluded",
                                      "fully_occluded")
_CLASS_COLORS = ("tab:green", "gold", "tab:orange", "tab:red")
_METHOD_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


# ----------------------------------------------------------------------------- axes-level plots

def plot_occlusion_bars(ax: Axes, classes: Mapping[str, Mapping[str, float]], *,
                        title: str = "occlusion severity") -> Axes:
    """Stacked bars of the four occlusion classes per dataset (paper Fig. occlusion-severity).

    Args:
        ax: a Cartesian axes.
        classes: ``{dataset: {class: fraction}}`` with the keys of :data:`OCCLUSION_CLASSES`;
            fractions of people in [0, 1] (each dataset's bar is drawn as given, not renormalised).
        title: axes title.
    Returns:
        ``ax``.
    Raises:
        InputError: no dataset, or a dataset without one of the four classes.
    """
    if not classes:
        raise InputError("plot_occlusion_bars: classes is empty, expected {dataset: {class: fraction}}")
    names = list(classes)
    values = np.zeros((len(names), len(OCCLUSION_CLASSES)))
    for i, name in enumerate(names):
        for j, key in enumerate(OCCLUSION_CLASSES):
            if key not in classes[name]:
                raise InputError(f"plot_occlusion_bars: dataset {name!r} lacks class {key!r}; "
                                 f"expected keys {list(OCCLUSION_CLASSES)}")
            values[i, j] = float(classes[name][key])
    x = np.arange(len(names))
    bottom = np.zeros(len(names))
    for j, key in enumerate(OCCLUSION_CLASSES):
        bars = ax.bar(x, values[:, j], bottom=bottom, color=_CLASS_COLORS[j], width=0.6,
                      label=key.replace("_", " "))
        ax.bar_label(bars, labels=[f"{100 * v:.0f}%" if v >= 0.04 else "" for v in values[:, j]],
                     label_type="center", fontsize="x-small")
        bottom += values[:, j]
    ax.set_xticks(x, names)
    ax.set_ylabel("fraction of people")
    ax.set_ylim(0.0, max(1.0, float(bottom.max())) * 1.02)
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title(title)
    return ax


def plot_mse_per_robot(ax: Axes, rows: Sequence[Mapping[str, object]], *, log_y: bool = False,
                       title: str = "MSE per trajectory, sorted by density") -> Axes:
    """Occupancy MSE of each robot trajectory, sorted by crowd density (paper Fig. Pred-results-MSE).

    Args:
        ax: a Cartesian axes.
        rows: one dict per (robot, method) with keys ``robot`` (id), ``density`` (mean local
            density around that robot, 1/m^2), ``method`` (name) and ``mse``.
        log_y: logarithmic MSE axis.
        title: axes title.
    Returns:
        ``ax``; x = robots in order of increasing density (ticks show the density).
    Raises:
        InputError: no rows, or a row without one of the four keys.

    Choice: a robot listed with several densities (one per method row) is placed by their mean.
    """
    if not rows:
        raise InputError("plot_mse_per_robot: rows is empty")
    need = ("robot", "density", "method", "mse")
    for k, row in enumerate(rows):
        missing = [key for key in need if key not in row]
        if missing:
            raise InputError(f"plot_mse_per_robot: row {k} lacks {missing}; expected keys {list(need)}")
    dens: dict[object, list[float]] = {}
    for row in rows:
        dens.setdefault(row["robot"], []).append(float(row["density"]))
    robots = sorted(dens, key=lambda r: (np.mean(dens[r]), str(r)))
    rank = {r: i for i, r in enumerate(robots)}
    methods = list(dict.fromkeys(str(row["method"]) for row in rows))
    for m, method in enumerate(methods):
        sel = [row for row in rows if str(row["method"]) == method]
        order = sorted(sel, key=lambda row: rank[row["robot"]])
        ax.plot([rank[row["robot"]] for row in order], [float(row["mse"]) for row in order],
                marker=_METHOD_MARKERS[m % len(_METHOD_MARKERS)], ls="-", lw=0.6, ms=4,
                color=f"C{m}", label=method)
    n = len(robots)
    step = max(1, n // 10)
    ticks = np.arange(0, n, step)
    ax.set_xticks(ticks, [f"{np.mean(dens[robots[i]]):.2f}" for i in ticks], fontsize="x-small")
    ax.set_xlabel("robot trajectories, by mean local density [1/m²]")
    ax.set_ylabel("occupancy MSE")
    if log_y:
        ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="x-small")
    ax.set_title(title)
    return ax


def plot_mse_table(ax: Axes, table: Mapping[str, Mapping[str, float]], *,
                   title: str = "metrics", fmt: str = ".3g") -> Axes:
    """A small text table: one row per method, one column per metric; axis off.

    Args:
        ax: any axes (its frame is hidden).
        table: ``{method: {metric: value}}``; a metric a method lacks is shown as "–".
        title: axes title.
        fmt: format spec of each value.
    Returns:
        ``ax``.
    """
    ax.axis("off")
    ax.set_title(title)
    if not table:
        ax.text(0.5, 0.5, "no metrics", ha="center", va="center", transform=ax.transAxes)
        return ax
    methods = list(table)
    metrics = list(dict.fromkeys(k for m in methods for k in table[m]))
    cells = [[format(float(table[m][k]), fmt) if k in table[m] else "–" for k in metrics]
             for m in methods]
    tab = ax.table(cellText=cells, rowLabels=methods, colLabels=metrics or [""], loc="center",
                   cellLoc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(9)
    tab.scale(1.0, 1.4)
    return ax


# ----------------------------------------------------------------------------- writers

def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: float = 100) -> Path:
    """Save ``fig`` atomically: a temp file in the target folder, then ``os.replace``.

    A reader never sees a half-written file, and a failed save leaves no temp file behind.

    Args:
        fig: the figure (any canvas; ``savefig`` picks the renderer for the format).
        path: output file; its suffix picks the format (``.png``, ``.pdf``, ``.svg``, ...).
        dpi: dots per inch.
    Returns:
        The path written.
    """
    out = Path(path)
    fmt = out.suffix.lstrip(".").lower() or "png"
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        fig.savefig(fh, format=fmt, dpi=dpi)
    log.debug("wrote %s", out)
    return out


def new_figure(*, figsize: tuple[float, float], dpi: float = 100,
               layout: str | None = "constrained") -> Figure:
    """A pyplot-free figure with an Agg canvas (no global state, any backend)."""
    fig = Figure(figsize=figsize, dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def write_report_figure(path: str | os.PathLike, *, scan: Scan, blind: BlindSpotGrid | None,
                        gt_pos: ArrayLike, gt_visible: ArrayLike, detections: Detections,
                        occ: OccupancyGrid, hypotheses: Sequence[Hypothesis], gt_hidden: ArrayLike,
                        obstacles: Obstacles | None, robot_pos: ArrayLike | None,
                        mse_table: Mapping[str, Mapping[str, float]] | None, title: str = "",
                        dpi: float = 100) -> Path:
    """One PNG summing up a frame: robot view, q(x), three hypotheses, metric table.

    Layout (2 x 3): top = robot view (rays, blind spots, detections), q(x) heat map, metric table;
    bottom = the first three hypotheses over the ground truth (empty panels say so).

    Args:
        path: output file (``.png``), written atomically.
        scan, blind, gt_pos, gt_visible, detections, obstacles: as in :func:`plot_robot_view`.
        occ: occupancy map q(x); its grid is the window of the map panels.
        hypotheses: imputed crowds; the first three are drawn.
        gt_hidden: (P,) bool, hidden ground-truth people, as in :func:`plot_hypothesis`.
        robot_pos: (2,) metres, world frame; ``None`` = ``scan.pose[:2]``.
        mse_table: ``{method: {metric: value}}`` for :func:`plot_mse_table`; ``None`` = none.
        title: figure title.
        dpi: dots per inch (the figure is 15 x 9.5 in, 1500 x 950 px at 100 dpi).
    Returns:
        The path written.
    """
    fig = new_figure(figsize=(15.0, 9.5), dpi=dpi)
    axes = fig.subplots(2, 3)
    rpos = scan.pose[:2] if robot_pos is None else robot_pos
    plot_robot_view(axes[0, 0], scan=scan, blind=blind, gt_pos=gt_pos, gt_visible=gt_visible,
                    detections=detections, obstacles=obstacles, grid=occ.grid)
    plot_occupancy(axes[0, 1], occ)
    plot_mse_table(axes[0, 2], mse_table or {})
    for k in range(3):
        ax = axes[1, k]
        if k < len(hypotheses):
            plot_hypothesis(ax, hypotheses[k], gt_pos=gt_pos, gt_hidden=gt_hidden,
                            detections=detections, grid=occ.grid, obstacles=obstacles,
                            robot_pos=rpos, legend=k == 0)
        else:
            ax.axis("off")
            ax.text(0.5, 0.5, f"no hypothesis {k}", ha="center", va="center", transform=ax.transAxes)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=dpi)


def can_write_gif() -> bool:
    """Whether Pillow is importable (matplotlib depends on it, so normally True)."""
    try:
        import PIL  # noqa: F401
    except ImportError:
        return False
    return True


def _frame_rgb(frame: Callable[[], Figure] | ArrayLike, dpi: float) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 of one frame: a figure-making callable is rendered with Agg."""
    if callable(frame):
        fig = frame()
        canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
        fig.set_dpi(dpi)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()
    a = np.asarray(frame)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ShapeError(f"write_gif: frame: expected (H, W, 3|4) RGB(A), found {a.shape}")
    if a.dtype.kind == "f":
        a = np.clip(np.rint(a * 255.0), 0, 255)
    return np.ascontiguousarray(a[..., :3].astype(np.uint8))


def write_gif(frames: Sequence[Callable[[], Figure] | ArrayLike], path: str | os.PathLike, *,
              fps: float = 5.0, dpi: float = 100) -> Path:
    """Write an animated GIF atomically from figure-making callables or RGB arrays.

    Args:
        frames: each is either a zero-argument callable returning a :class:`Figure`, or an
            (H, W, 3|4) array (uint8 0-255, or float 0-1); all frames must have the same size.
        path: output ``.gif``.
        fps: frames per second.
        dpi: resolution at which figure frames are rendered.
    Returns:
        The path written.
    Raises:
        InputError: no frames or ``fps <= 0``.
        ShapeError: a frame of another size or layout than the first.
        SocialfgError: Pillow is missing (check :func:`can_write_gif` first to skip GIFs).

    Choice: frames go to Pillow directly (what ``matplotlib.animation.PillowWriter`` does inside)
    instead of through ``PillowWriter``, which grabs one fixed figure and would re-rasterise
    array frames, blurring them by a pixel.
    """
    if not frames:
        raise InputError("write_gif: frames is empty")
    if not fps > 0:
        raise InputError(f"write_gif: fps must be > 0, found {fps}")
    if not can_write_gif():
        raise SocialfgError("write_gif: Pillow is not installed; check can_write_gif() to skip GIFs")
    from PIL import Image

    rgb = [_frame_rgb(f, dpi) for f in frames]
    for k, a in enumerate(rgb):
        if a.shape != rgb[0].shape:
            raise ShapeError(f"write_gif: frame {k}: expected size {rgb[0].shape}, found {a.shape}")
    images = [Image.fromarray(a) for a in rgb]
    out = Path(path)
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        images[0].save(fh, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(round(1000.0 / fps)), loop=0)
    return out
