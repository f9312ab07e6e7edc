"""The robot's view of one frame: blind spots, LiDAR rays, people, detections, walls.

Everything here draws onto a given ``Axes`` and returns it (STYLE.md §Plotting); no pyplot,
no backend choice, no ``show``. The small ``_draw_*`` helpers are shared by the other plotting
modules of this stage.
"""
from __future__ import annotations

import logging

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from numpy.typing import ArrayLike, NDArray

from socialfg.errors import ShapeError
from socialfg.types import BlindSpotGrid, Detections, GridSpec, Obstacles, Scan

log = logging.getLogger(__name__)

# Colours by role, shared by every figure of the stage so that a person looks the same everywhere.
VISIBLE_COLOR = "tab:blue"
HIDDEN_COLOR = "tab:red"
ROBOT_COLOR = "tab:green"
VIRTUAL_COLOR = "tab:orange"
DETECTION_COLOR = "black"
WALL_COLOR = "black"
RAY_COLOR = "goldenrod"


def grid_extent(grid: GridSpec) -> tuple[float, float, float, float]:
    """``imshow`` extent of a grid: ``(x0, x1, y0, y1)`` in metres, world frame.

    Use with ``origin="lower"``: row 0 (lowest y) at the bottom, columns along x.
    """
    h, w = grid.shape
    x0, y0 = float(grid.origin[0]), float(grid.origin[1])
    return (x0, x0 + w / grid.cells_per_m, y0, y0 + h / grid.cells_per_m)


def _points(name: str, pos: ArrayLike) -> NDArray[np.float64]:
    """(P, 2) float64 from anything array-like; ``ShapeError`` naming ``name`` otherwise."""
    p = np.asarray(pos, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 2))
    if p.ndim != 2 or p.shape[1] != 2:
        raise ShapeError(f"{name}: expected shape (P, 2), found {p.shape}")
    return p


def _mask(name: str, mask: ArrayLike, n: int) -> NDArray[np.bool_]:
    """(n,) bool; ``ShapeError`` naming ``name`` otherwise."""
    m = np.asarray(mask, dtype=bool).reshape(-1)
    if m.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},), found {m.shape}")
    return m


def _draw_circles(ax: Axes, pos: NDArray, radius: float, *, color: str, filled: bool,
                  alpha: float = 1.0, zorder: float = 3, linewidth: float = 1.2) -> None:
    """Circles of ``radius`` metres (data units, so they scale with the view)."""
    if len(pos) == 0:
        return
    patches = [Circle((float(x), float(y)), radius) for x, y in pos]
    coll = PatchCollection(patches, match_original=False, zorder=zorder, linewidths=linewidth,
                           edgecolors=color, facecolors=color if filled else "none", alpha=alpha)
    ax.add_collection(coll)


def _draw_people(ax: Axes, pos: NDArray, visible: NDArray, radius: float) -> None:
    """Ground-truth people: visible ones blue, hidden ones red, both hollow."""
    _draw_circles(ax, pos[visible], radius, color=VISIBLE_COLOR, filled=False)
    _draw_circles(ax, pos[~visible], radius, color=HIDDEN_COLOR, filled=False)


def _draw_detections(ax: Axes, detections: Detections | None) -> None:
    if detections is not None and len(detections) > 0:
        ax.scatter(detections.pos[:, 0], detections.pos[:, 1], marker="x", s=30,
                   c=DETECTION_COLOR, linewidths=1.2, zorder=5)


def _draw_obstacles(ax: Axes, obstacles: Obstacles | None) -> None:
    if obstacles is not None and len(obstacles.segments) > 0:
        ax.add_collection(LineCollection(obstacles.segments, colors=WALL_COLOR, linewidths=2.0,
                                         zorder=4))


def _draw_robot(ax: Axes, pos: ArrayLike, heading: float | None, radius: float) -> None:
    """The robot as a filled green disc, with a heading arrow when ``heading`` is given."""
    x, y = (float(v) for v in np.asarray(pos, dtype=np.float64).reshape(2))
    ax.add_patch(Circle((x, y), radius, facecolor=ROBOT_COLOR, edgecolor="darkgreen", zorder=6))
    if heading is not None:
        length = 2.5 * radius
        ax.arrow(x, y, length * np.cos(heading), length * np.sin(heading), width=0.25 * radius,
                 length_includes_head=True, color="darkgreen", zorder=7)


def _set_window(ax: Axes, grid: GridSpec | None) -> None:
    """Equal aspect; limits = the grid window when there is one, else the data."""
    ax.set_aspect("equal")
    if grid is not None:
        x0, x1, y0, y1 = grid_extent(grid)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    else:
        ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _legend_handles(*, rays: bool, detections: bool, virtual: bool, walls: bool) -> list[Line2D]:
    """Proxy artists: patch collections do not make legend entries of their own."""
    h = [Line2D([], [], marker="o", ls="", mfc="none", mec=VISIBLE_COLOR, label="visible person"),
         Line2D([], [], marker="o", ls="", mfc="none", mec=HIDDEN_COLOR, label="hidden person"),
         Line2D([], [], marker="o", ls="", mfc=ROBOT_COLOR, mec="darkgreen", label="robot")]
    if virtual:
        h.append(Line2D([], [], marker="o", ls="", mfc=VIRTUAL_COLOR, mec=VIRTUAL_COLOR,
                        alpha=0.7, label="imputed person"))
    if detections:
        h.append(Line2D([], [], marker="x", ls="", color=DETECTION_COLOR, label="detection"))
    if rays:
        h.append(Line2D([], [], color=RAY_COLOR, lw=0.8, label="LiDAR ray"))
    if walls:
        h.append(Line2D([], [], color=WALL_COLOR, lw=2.0, label="wall"))
    return h


def plot_robot_view(ax: Axes, *, scan: Scan, blind: BlindSpotGrid | None, gt_pos: ArrayLike,
                    gt_visible: ArrayLike, detections: Detections | None,
                    obstacles: Obstacles | None, robot_radius: float = 0.3,
                    person_radius: float = 0.25, max_rays_drawn: int = 360,
                    grid: GridSpec | None = None, legend: bool = True) -> Axes:
    """Draw what the robot sees (paper Fig. 1, top right): blind spots, rays, people, detections.

    Args:
        ax: a Cartesian axes.
        scan: the LiDAR scan; rays with a return are drawn from the robot to their hit points.
        blind: visibility map; ``p_unseen`` shaded grey (white = seen free). ``None``: no shading.
        gt_pos: (P, 2) float64, metres, world frame, ground-truth people (robot excluded).
        gt_visible: (P,) bool, True = seen by the LiDAR (blue), False = hidden (red).
        detections: drawn as black crosses; ``None`` draws none.
        obstacles: walls, drawn as black lines; ``None`` draws none.
        robot_radius: metres.
        person_radius: metres, radius of each person's circle.
        max_rays_drawn: at most this many rays with a return are drawn, evenly subsampled.
        grid: window of the view; default ``blind.grid``; with neither, the data limits.
        legend: add a legend.
    Returns:
        ``ax``.
    Raises:
        ShapeError: ``gt_pos`` / ``gt_visible`` of the wrong shape.
    """
    pos = _points("plot_robot_view: gt_pos", gt_pos)
    vis = _mask("plot_robot_view: gt_visible", gt_visible, len(pos))
    window = grid if grid is not None else (blind.grid if blind is not None else None)
    if blind is not None:
        # vmax 2 maps p_unseen = 1 to mid grey, so people and rays stay readable on top.
        ax.imshow(blind.p_unseen, cmap="Greys", vmin=0.0, vmax=2.0, origin="lower",
                  extent=grid_extent(blind.grid), interpolation="nearest", zorder=0)

    hits = scan.points()
    if len(hits) > 0 and max_rays_drawn > 0:
        step = max(1, int(np.ceil(len(hits) / max_rays_drawn)))
        ends = hits[::step]
        origin = np.broadcast_to(scan.pose[:2], ends.shape)
        ax.add_collection(LineCollection(np.stack([origin, ends], axis=1), colors=RAY_COLOR,
                                         linewidths=0.4, alpha=0.6, zorder=1))
        ax.scatter(hits[:, 0], hits[:, 1], s=2, c="dimgray", zorder=2, linewidths=0)

    _draw_obstacles(ax, obstacles)
    _draw_people(ax, pos, vis, person_radius)
    _draw_detections(ax, detections)
    _draw_robot(ax, scan.pose[:2], float(scan.pose[2]), robot_radius)
    _set_window(ax, window)
    if window is None:
        ax.update_datalim(np.vstack([pos, hits, scan.pose[None, :2]]))
        ax.autoscale_view()
    if legend:
        ax.legend(handles=_legend_handles(rays=len(hits) > 0, detections=detections is not None,
                                          virtual=False, walls=obstacles is not None),
                  loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, fontsize="x-small",
                  frameon=False)
    ax.set_title(f"robot view, t = {scan.t:.2f} s")
    return ax
