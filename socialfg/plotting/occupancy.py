"""Maps on the robot's grid: q(x) heat maps, ground-truth KDEs, imputed hypotheses."""
from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from numpy.typing import ArrayLike

from socialfg.errors import ShapeError
from socialfg.plotting.scene import (
    VIRTUAL_COLOR,
    _draw_circles,
    _draw_detections,
    _draw_obstacles,
    _draw_people,
    _draw_robot,
    _legend_handles,
    _mask,
    _points,
    _set_window,
    grid_extent,
)
from socialfg.types import Detections, GridSpec, Hypothesis, Obstacles, OccupancyGrid


def _heat_map(ax: Axes, values: np.ndarray, grid: GridSpec, *, cmap: str, vmax: float | None,
              colorbar: bool, label: str) -> Axes:
    im = ax.imshow(values, cmap=cmap, vmin=0.0, vmax=vmax, origin="lower",
                   extent=grid_extent(grid), interpolation="nearest")
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=label)
    _set_window(ax, grid)
    return ax


def plot_occupancy(ax: Axes, occ: OccupancyGrid, *, cmap: str = "magma", vmax: float | None = None,
                   colorbar: bool = True, title: str = "q(x) = p(o(x)=1 | Z)") -> Axes:
    """Heat map of the occupancy probability q(x) (paper Eq. product_p(ties)).

    Args:
        ax: a Cartesian axes.
        occ: the occupancy grid; ``q`` (H, W) in [0, 1].
        cmap: matplotlib colormap name.
        vmax: top of the colour scale; ``None`` = the map's maximum.
        colorbar: add a colour bar beside ``ax``.
        title: axes title.
    Returns:
        ``ax``.
    """
    _heat_map(ax, occ.q, occ.grid, cmap=cmap, vmax=vmax, colorbar=colorbar, label="q(x)")
    ax.set_title(title)
    return ax


def plot_kde(ax: Axes, pi: ArrayLike, grid: GridSpec, *, title: str, cmap: str = "viridis",
             vmax: float | None = None, colorbar: bool = True) -> Axes:
    """Heat map of a kernel density map pi(x) of people (paper §Performance Evaluation).

    Args:
        ax: a Cartesian axes.
        pi: (H, W) float64, density on ``grid`` (any non-negative unit; the colour bar shows it).
        grid: the grid of ``pi``.
        title: axes title.
        cmap, vmax, colorbar: as in :func:`plot_occupancy`.
    Returns:
        ``ax``.
    Raises:
        ShapeError: ``pi`` not of shape ``grid.shape``.
    """
    p = np.asarray(pi, dtype=np.float64)
    if p.shape != grid.shape:
        raise ShapeError(f"plot_kde: pi: expected shape {grid.shape}, found {p.shape}")
    _heat_map(ax, p, grid, cmap=cmap, vmax=vmax, colorbar=colorbar, label="density")
    ax.set_title(title)
    return ax


def plot_hypothesis(ax: Axes, hyp: Hypothesis, *, gt_pos: ArrayLike, gt_hidden: ArrayLike,
                    detections: Detections, grid: GridSpec, obstacles: Obstacles | None = None,
                    robot_pos: ArrayLike | None = None, person_radius: float = 0.25,
                    robot_radius: float = 0.3, legend: bool = True) -> Axes:
    """One imputed crowd over the ground truth (paper Fig. imputation-results).

    Args:
        ax: a Cartesian axes.
        hyp: the hypothesis; its virtual agents are drawn as orange filled discs.
        gt_pos: (P, 2) float64, metres, world frame, ground-truth people.
        gt_hidden: (P,) bool, True = hidden from the robot (red hollow), else visible (blue hollow).
        detections: black crosses.
        grid: window of the view (the robot's local grid).
        obstacles: walls; ``None`` draws none.
        robot_pos: (2,) metres, world frame; ``None`` draws no robot.
        person_radius, robot_radius: metres.
        legend: add a legend.
    Returns:
        ``ax``.
    Raises:
        ShapeError: ``gt_pos`` / ``gt_hidden`` of the wrong shape.
    """
    pos = _points("plot_hypothesis: gt_pos", gt_pos)
    hidden = _mask("plot_hypothesis: gt_hidden", gt_hidden, len(pos))
    _draw_obstacles(ax, obstacles)
    _draw_circles(ax, hyp.pos, person_radius, color=VIRTUAL_COLOR, filled=True, alpha=0.7, zorder=2)
    _draw_people(ax, pos, ~hidden, person_radius)
    _draw_detections(ax, detections)
    if robot_pos is not None:
        _draw_robot(ax, robot_pos, None, robot_radius)
    _set_window(ax, grid)
    if legend:
        ax.legend(handles=_legend_handles(rays=False, detections=True, virtual=True,
                                          walls=obstacles is not None),
                  loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, fontsize="x-small",
                  frameon=False)
    ax.set_title(f"hypothesis {hyp.h}: {len(hyp)} imputed, error {hyp.error:.3g}")
    return ax
