"""Paper figures built from the stage plots: occlusion severity, tie grids, entropies, examples.

Every function draws on a given :class:`~matplotlib.axes.Axes` or :class:`~matplotlib.figure.Figure`
and returns it (STYLE.md §Plotting); files are written only by :func:`~socialfg.plotting.save_figure`.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import ArrayLike

from socialfg.errors import InputError
from socialfg.plotting.occupancy import plot_hypothesis, plot_occupancy
from socialfg.plotting.report import plot_occlusion_bars
from socialfg.plotting.scene import (
    DETECTION_COLOR,
    _draw_obstacles,
    _draw_people,
    _draw_robot,
    _legend_handles,
    _mask,
    _points,
    _set_window,
    plot_robot_view,
)
from socialfg.plotting.ties import plot_tie_histogram
from socialfg.types import BlindSpotGrid, Detections, GridSpec, Hypothesis, Obstacles, OccupancyGrid, Scan, TieModel

#: Tie classes in drawing order (paper Fig. p-ties: strong left, absent right).
TIE_KINDS: tuple[str, ...] = ("strong", "absent")
_TIE_COLORS = {"strong": "tab:green", "absent": "tab:gray"}
RAW_DETECTION_COLOR = "tab:purple"
Window = tuple[float, float, float, float]


# ----------------------------------------------------------------------------- occlusion severity

def plot_occlusion_groups(fig: Figure, groups: Mapping[str, Mapping[str, Mapping[str, float]]], *,
                          counts: Mapping[str, Mapping[str, int]] | None = None,
                          title: str = "occlusion severity") -> Figure:
    """One panel of stacked occlusion-class bars per dataset family (paper Fig. occlusion-severity).

    The paper shows four panels (ETH / Zara / HERMES uni-directional / bi-directional); each
    panel here holds one bar per recording of that family (:func:`plot_occlusion_bars`).

    Args:
        fig: an (empty) figure; one axes per group is added, in one row, sharing the y axis.
        groups: ``{family: {dataset: {class: fraction}}}`` with the keys of
            :data:`~socialfg.plotting.OCCLUSION_CLASSES`; fractions of person-frames in [0, 1].
        counts: optional ``{family: {dataset: n}}`` person-frames behind each bar, written under
            its label.
        title: figure title.
    Returns:
        ``fig``; only the last panel keeps a legend.
    Raises:
        InputError: no group, an empty group, or a dataset lacking a class.
    """
    if not groups:
        raise InputError("plot_occlusion_groups: groups is empty, expected {family: {dataset: {class: fraction}}}")
    widths = []
    for name, classes in groups.items():
        if not classes:
            raise InputError(f"plot_occlusion_groups: group {name!r} has no dataset")
        widths.append(len(classes))
    axes = fig.subplots(1, len(groups), sharey=True, squeeze=False, gridspec_kw={"width_ratios": widths})[0]
    for k, (ax, (name, classes)) in enumerate(zip(axes, groups.items())):
        plot_occlusion_bars(ax, classes, title=name)
        labels = _short_labels(list(classes))
        n = (counts or {}).get(name, {})
        labels = [f"{lab}\nn={n[d]:,}" if d in n else lab for lab, d in zip(labels, classes)]
        ax.set_xticks(np.arange(len(classes)), labels, fontsize="x-small")
        if k > 0:
            ax.set_ylabel("")
        if k < len(groups) - 1:
            ax.get_legend().remove()
    if title:
        fig.suptitle(title)
    return fig


def _short_labels(datasets: list[str]) -> list[str]:
    """Tick labels without the first word when every multi-word name of a panel shares it.

    ``["HERMES uo-050", "HERMES uo-180", "pooled"]`` -> ``["uo-050", "uo-180", "pooled"]``.
    """
    parts = [d.partition(" ") for d in datasets]
    heads = {head for head, _, tail in parts if tail}
    if len(heads) != 1:
        return list(datasets)
    return [tail if tail else head for head, _, tail in parts]


# ----------------------------------------------------------------------------- tie distributions

def plot_tie_grid(fig: Figure, models: Mapping[str, TieModel], *,
                  entropies: Mapping[str, Mapping[str, float]] | None = None,
                  cmap: str = "viridis") -> Figure:
    """Grid of polar tie histograms: one row per dataset, columns strong / absent (paper Fig. p-ties).

    Args:
        fig: an (empty) figure; ``2 * len(models)`` polar axes are added to it.
        models: ``{dataset: TieModel}``, in row order.
        entropies: optional ``{dataset: {"strong": H, "absent": H}}`` normalised entropies
            (paper Fig. Entropies), shown in the panel titles.
        cmap: colour map; every panel has its own scale (densities differ by an order of magnitude).
    Returns:
        ``fig``.
    Raises:
        InputError: no model.
    """
    if not models:
        raise InputError("plot_tie_grid: models is empty, expected {dataset: TieModel}")
    ent = entropies or {}
    n = len(models)
    for i, (name, model) in enumerate(models.items()):
        for j, kind in enumerate(TIE_KINDS):
            ax = fig.add_subplot(n, len(TIE_KINDS), i * len(TIE_KINDS) + j + 1, projection="polar")
            count = model.n_strong if kind == "strong" else model.n_absent
            label = f"{name}: {kind} (n = {count:,})"
            if kind in ent.get(name, {}):
                label += f"\nnormalised entropy {ent[name][kind]:.3f}"
            plot_tie_histogram(ax, getattr(model, kind), model.r_edges, model.theta_edges, title=label,
                               cmap=cmap)
            ax.title.set_fontsize("small")
    return fig


def plot_entropy_bars(ax: Axes, entropies: Mapping[str, Mapping[str, float]], *,
                      title: str = "normalised entropy of the tie distributions") -> Axes:
    r"""Grouped bars of the normalised entropies :math:`\bar H` of strong and absent ties (paper Fig. Entropies).

    Args:
        ax: a Cartesian axes.
        entropies: ``{dataset: {"strong": H, "absent": H}}``, each H in [0, 1].
        title: axes title.
    Returns:
        ``ax``: two bars per dataset (strong, absent), labelled with their values; y from 0 to 1.
    Raises:
        InputError: no dataset, or a dataset without one of the two kinds.
    """
    if not entropies:
        raise InputError("plot_entropy_bars: entropies is empty, expected {dataset: {'strong': H, 'absent': H}}")
    names = list(entropies)
    for name in names:
        missing = [k for k in TIE_KINDS if k not in entropies[name]]
        if missing:
            raise InputError(f"plot_entropy_bars: dataset {name!r} lacks {missing}; expected keys {list(TIE_KINDS)}")
    x = np.arange(len(names))
    width = 0.38
    for j, kind in enumerate(TIE_KINDS):
        vals = np.array([float(entropies[n][kind]) for n in names])
        bars = ax.bar(x + (j - 0.5) * width, vals, width=width, color=_TIE_COLORS[kind], label=f"{kind} ties")
        ax.bar_label(bars, labels=[f"{v:.2f}" for v in vals], fontsize="xx-small", padding=1)
    ax.set_xticks(x, names, rotation=35, ha="right", fontsize="x-small")
    ax.set_ylim(0.0, 1.15)  # headroom for the legend above the bars
    ax.set_ylabel("normalised entropy H̄")
    ax.legend(fontsize="x-small", loc="upper center", ncol=len(TIE_KINDS))
    ax.set_title(title)
    return ax


# ----------------------------------------------------------------------------- qualitative examples

def plot_tracks(ax: Axes, *, tracks: Detections, raw: Detections | None, gt_pos: ArrayLike,
                gt_hidden: ArrayLike, obstacles: Obstacles | None, robot_pos: ArrayLike,
                robot_heading: float | None = None, grid: GridSpec | None = None,
                person_radius: float = 0.25, robot_radius: float = 0.3, legend: bool = True,
                title: str = "detections and tracks") -> Axes:
    """What the robot believes: raw detections, tracks with their velocities, over the ground truth.

    Args:
        ax: a Cartesian axes.
        tracks: the believed agents (tracks as detections); black dots with velocity arrows
            (arrow length = 1 s of motion).
        raw: the detector's output on the scan, purple ``+``; ``None`` draws none.
        gt_pos: (P, 2) float64, metres, world frame, ground-truth people.
        gt_hidden: (P,) bool, True = hidden (red hollow), else visible (blue hollow).
        obstacles: walls; ``None`` draws none.
        robot_pos: (2,) metres, world frame; robot_heading: radians, world (``None``: no arrow).
        grid: window of the view; ``None`` = the data limits.
        person_radius, robot_radius: metres.
        legend: add a legend.
        title: axes title (the counts are appended).
    Returns:
        ``ax``.
    Raises:
        ShapeError: ``gt_pos`` / ``gt_hidden`` of the wrong shape.
    """
    pos = _points("plot_tracks: gt_pos", gt_pos)
    hidden = _mask("plot_tracks: gt_hidden", gt_hidden, len(pos))
    _draw_obstacles(ax, obstacles)
    _draw_people(ax, pos, ~hidden, person_radius)
    if raw is not None and len(raw) > 0:
        ax.scatter(raw.pos[:, 0], raw.pos[:, 1], marker="+", s=40, c=RAW_DETECTION_COLOR, linewidths=1.0,
                   zorder=4)
    if len(tracks) > 0:
        ax.scatter(tracks.pos[:, 0], tracks.pos[:, 1], marker="o", s=12, c=DETECTION_COLOR, zorder=5)
        ax.quiver(tracks.pos[:, 0], tracks.pos[:, 1], tracks.vel[:, 0], tracks.vel[:, 1], angles="xy",
                  scale_units="xy", scale=1.0, width=0.004, color=DETECTION_COLOR, zorder=5)
    _draw_robot(ax, robot_pos, robot_heading, robot_radius)
    _set_window(ax, grid)
    if grid is None:
        ax.update_datalim(np.vstack([pos, tracks.pos, np.asarray(robot_pos, dtype=np.float64).reshape(1, 2)]))
        ax.autoscale_view()
    if legend:
        ax.legend(handles=track_legend_handles(), loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3,
                  fontsize="x-small", frameon=False)
    n_raw = 0 if raw is None else len(raw)
    ax.set_title(f"{title}: {n_raw} detections, {len(tracks)} tracks")
    return ax


def track_legend_handles() -> list[Line2D]:
    """Legend proxies for :func:`plot_tracks` (people, robot, raw detections, tracks)."""
    h = _legend_handles(rays=False, detections=False, virtual=False, walls=False)
    h.append(Line2D([], [], marker="+", ls="", color=RAW_DETECTION_COLOR, label="raw detection"))
    h.append(Line2D([], [], marker="o", ls="-", ms=4, color=DETECTION_COLOR, label="track + velocity"))
    return h


@dataclass(frozen=True)
class ExamplePanels:
    """Everything one qualitative example (paper Fig. imputation-results) draws.

    Attributes:
        title: column title (dataset, robot, frame).
        scan, blind: the robot's LiDAR scan and visibility map.
        gt_pos: (P, 2) float64, metres, world frame, ground-truth people (robot excluded).
        gt_hidden: (P,) bool, True = not accounted for by any detection.
        raw: the detector's output; tracks: the believed agents (tracks as detections).
        occupancy: q(x) before any virtual agent.
        hypothesis: the imputed crowd drawn in panel (d).
        obstacles: walls.
        robot_pos: (2,) metres; robot_heading: radians, world frame.
        window: ``(x0, x1, y0, y1)`` metres, world frame, of every panel; ``None`` = the grid.
    """

    title: str
    scan: Scan
    blind: BlindSpotGrid
    gt_pos: np.ndarray
    gt_hidden: np.ndarray
    raw: Detections | None
    tracks: Detections
    occupancy: OccupancyGrid
    hypothesis: Hypothesis
    obstacles: Obstacles | None
    robot_pos: np.ndarray
    robot_heading: float
    window: Window | None = None


#: Row titles of :func:`plot_examples`.
EXAMPLE_PANELS: tuple[str, ...] = ("(a) ground truth + LiDAR", "(b) detections / tracks", "(c) q(x)",
                                   "(d) imputed crowd")


def plot_example_column(axes: Sequence[Axes], ex: ExamplePanels, *, legend: bool = False) -> Sequence[Axes]:
    """The four panels of one qualitative example (paper Fig. imputation-results).

    (a) ground-truth crowd with LiDAR rays and blind spots, visible (blue) / hidden (red) people
    (:func:`plot_robot_view`); (b) raw detections and tracks (:func:`plot_tracks`); (c) q(x)
    (:func:`plot_occupancy`); (d) one imputed crowd over the ground truth (:func:`plot_hypothesis`).

    Choice: "visible" in panel (a) means accounted for by a detection (``~gt_hidden``), not hit by
    rays, so that a person keeps one colour in all four panels.

    Args:
        axes: four Cartesian axes, in panel order.
        ex: the example.
        legend: give each panel its own legend (a figure usually carries one shared legend instead).
    Returns:
        ``axes``.
    Raises:
        InputError: not four axes.
    """
    if len(axes) != len(EXAMPLE_PANELS):
        raise InputError(f"plot_example_column: expected {len(EXAMPLE_PANELS)} axes, found {len(axes)}")
    a, b, c, d = axes
    grid = ex.occupancy.grid
    plot_robot_view(a, scan=ex.scan, blind=ex.blind, gt_pos=ex.gt_pos, gt_visible=~ex.gt_hidden,
                    detections=None, obstacles=ex.obstacles, grid=grid, legend=legend)
    plot_tracks(b, tracks=ex.tracks, raw=ex.raw, gt_pos=ex.gt_pos, gt_hidden=ex.gt_hidden,
                obstacles=ex.obstacles, robot_pos=ex.robot_pos, robot_heading=ex.robot_heading, grid=grid,
                legend=legend, title=EXAMPLE_PANELS[1])
    plot_occupancy(c, ex.occupancy, vmax=1.0, colorbar=True)
    plot_hypothesis(d, ex.hypothesis, gt_pos=ex.gt_pos, gt_hidden=ex.gt_hidden, detections=ex.tracks,
                    grid=grid, obstacles=ex.obstacles, robot_pos=ex.robot_pos, legend=legend)
    a.set_title(f"{ex.title}\n{EXAMPLE_PANELS[0]}", fontsize="small")
    b.title.set_fontsize("small")
    for ax, name in zip((c, d), EXAMPLE_PANELS[2:]):
        ax.set_title(f"{name}: {ax.get_title()}", fontsize="small")
    if ex.window is not None:
        x0, x1, y0, y1 = ex.window
        for ax in axes:
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
    return axes


def plot_examples(fig: Figure, examples: Sequence[ExamplePanels]) -> Figure:
    """Qualitative examples side by side: one column per example, rows (a)-(d) (paper Fig. imputation-results).

    Args:
        fig: an (empty) figure; ``4 * len(examples)`` axes are added, plus q(x) colour bars.
        examples: the examples, in column order.
    Returns:
        ``fig`` with one shared legend at the bottom.
    Raises:
        InputError: no example.
    """
    if not examples:
        raise InputError("plot_examples: examples is empty")
    axes = fig.subplots(len(EXAMPLE_PANELS), len(examples), squeeze=False)
    for k, ex in enumerate(examples):
        plot_example_column(list(axes[:, k]), ex)
    handles = _legend_handles(rays=True, detections=False, virtual=True, walls=True) + track_legend_handles()[3:]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize="small", frameon=False)
    return fig


def corridor_window(obstacles: Obstacles, grid: GridSpec, *, margin_m: float = 1.0) -> Window | None:
    """View window cropped to the walls' y extent (a corridor), within the grid; ``None`` without walls.

    Choice: HERMES corridors are 1.8-3.6 m wide inside a 16 m square window, so cropping y to the
    walls plus ``margin_m`` keeps the people large enough to read.

    Args:
        obstacles: the scene's walls.
        grid: the robot's local grid.
        margin_m: metres kept beyond the outermost wall.
    Returns:
        ``(x0, x1, y0, y1)`` metres, world frame, or ``None`` when there is no wall.
    """
    if len(obstacles.segments) == 0:
        return None
    x0, x1 = float(grid.origin[0]), float(grid.origin[0] + grid.shape[1] / grid.cells_per_m)
    g0, g1 = float(grid.origin[1]), float(grid.origin[1] + grid.shape[0] / grid.cells_per_m)
    ys = obstacles.segments[:, :, 1]
    y0, y1 = max(g0, float(ys.min()) - margin_m), min(g1, float(ys.max()) + margin_m)
    if y1 <= y0:
        return None
    return (x0, x1, y0, y1)


def plot_reliability(ax: Axes, diagrams: Mapping[str, Mapping[str, Sequence[float]]], *,
                     title: str = "Reliability of q(x) on unseen cells") -> Axes:
    """Reliability diagram: mean predicted q per bin against the frequency of a hidden person.

    Args:
        ax: a Cartesian axes.
        diagrams: per dataset, the ``reliability`` entry of an evaluation summary (keys
            ``predicted``, ``frequency``, ``n_cells`` and optionally ``occupancy``, the mean hidden
            occupancy map that q is calibrated to estimate; NaN or 0 cells = empty bin, skipped).
        title: axes title.
    Returns:
        ``ax`` with the diagonal (perfect calibration) and one marker line per dataset.
    """
    ax.plot([0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="calibrated")
    for name, d in diagrams.items():
        p = np.asarray(d["predicted"], dtype=float)
        n = np.asarray(d["n_cells"], dtype=float)
        key = "occupancy" if "occupancy" in d else "frequency"
        f = np.asarray(d[key], dtype=float)
        ok = (n > 0) & np.isfinite(p) & np.isfinite(f)
        if ok.any():
            line, = ax.plot(p[ok], f[ok], marker="o", linewidth=1, label=name)
            if key == "occupancy":  # the hit rate within 0.5 m, same colour, dotted
                g = np.asarray(d["frequency"], dtype=float)
                ax.plot(p[ok], g[ok], linestyle=":", marker=".", linewidth=1, color=line.get_color())
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("predicted q(x)")
    ax.set_ylabel("observed hidden occupancy (solid)\nP(hidden person within 0.5 m) (dotted)")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower right")
    return ax


# ----------------------------------------------------------------------------- benchmark scaling

BENCH_STAGES: tuple[str, ...] = ("detection", "tracking_fg", "communities_territory", "imputation", "fg_graph",
                                 "evaluation_kde", "total_ties", "total_fg")


def plot_bench_scaling(ax: Axes, records: Sequence[Mapping], *, hypotheses: int = 10,
                       stages: Sequence[str] = BENCH_STAGES) -> Axes:
    """Median ms per frame against the people in range (synthetic crowds of ``socialfg bench``),
    one line per stage at H = ``hypotheses`` (H-free stages as they are); the reference path
    (``reference_ms``) dashed in the same colour. Log-log, with a slope-1 guide (linear cost)."""
    syn = [r for r in records if str(r.get("source", "")).startswith("synthetic")]
    if not syn:
        raise InputError("plot_bench_scaling: no synthetic-crowd records (run bench with --crowd-sizes)")
    for i, stage in enumerate(stages):
        rows = sorted((r for r in syn if r["stage"] == stage and r["H"] in (None, hypotheses)), key=lambda r: r["people"])
        if not rows:
            continue
        color = f"C{i}"
        x = [r["people"] for r in rows]
        ax.plot(x, [r["median_ms"] for r in rows], "o-", color=color, label=stage)
        ref = [(r["people"], r["reference_ms"]) for r in rows if r["reference_ms"] is not None]
        if ref:
            ax.plot(*zip(*ref), "x--", color=color, label=f"{stage} (reference)")
    xs = np.array([min(r["people"] for r in syn), max(r["people"] for r in syn)], dtype=float)
    ax.plot(xs, xs / xs[0] * 1.0, ":", color="0.5", label="slope 1 (linear)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("people within range")
    ax.set_ylabel(f"median ms per frame (H = {hypotheses})")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    return ax


def save_bench_scaling(records: Sequence[Mapping], path, *, hypotheses: int = 10):
    """:func:`plot_bench_scaling` on a new Agg figure, written atomically to ``path``."""
    from socialfg.plotting.report import new_figure, save_figure

    fig = new_figure(figsize=(7.0, 5.0))
    plot_bench_scaling(fig.add_subplot(1, 1, 1), records, hypotheses=hypotheses)
    return save_figure(fig, path)
