"""Polar histograms of social ties, p(delta | tau, H) (paper Fig. p-ties)."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from socialfg.errors import InputError, ShapeError
from socialfg.types import TieModel


def plot_tie_histogram(ax: Axes, density: ArrayLike, r_edges: ArrayLike, theta_edges: ArrayLike,
                       *, title: str, cmap: str = "viridis", vmax: float | None = None,
                       colorbar: bool = True) -> Axes:
    """Polar histogram of where j stands in agent i's frame (paper Eq. 1, Fig. p-ties).

    Args:
        ax: a polar axes (``subplot_kw={"projection": "polar"}``).
        density: (Br, Bt) float64, per m^2.
        r_edges: (Br+1,) float64, metres.
        theta_edges: (Bt+1,) float64, radians, agent frame (0 = forward, counter-clockwise).
        title: axes title.
        cmap, vmax: colour map and top of its scale (``None`` = the maximum).
        colorbar: add a colour bar beside ``ax``.
    Returns:
        ``ax``, with 0 rad (agent forward) pointing up and positive angles (agent's left) to the left.
    Raises:
        InputError: ``ax`` is not polar.
        ShapeError: ``density`` does not match the edges.
    """
    if ax.name != "polar":
        raise InputError(f"plot_tie_histogram: needs a polar Axes (projection='polar'), found {ax.name!r}")
    d = np.asarray(density, dtype=np.float64)
    r = np.asarray(r_edges, dtype=np.float64).reshape(-1)
    th = np.asarray(theta_edges, dtype=np.float64).reshape(-1)
    if d.shape != (len(r) - 1, len(th) - 1):
        raise ShapeError(f"plot_tie_histogram: density: expected shape {(len(r) - 1, len(th) - 1)}, "
                         f"found {d.shape}")
    theta_grid, r_grid = np.meshgrid(th, r)
    mesh = ax.pcolormesh(theta_grid, r_grid, d, cmap=cmap, vmin=0.0, vmax=vmax, shading="flat")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(1)
    ax.set_ylim(0.0, float(r[-1]))
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize="x-small")
    if colorbar:
        ax.figure.colorbar(mesh, ax=ax, fraction=0.046, pad=0.1, label="density [1/m²]")
    ax.set_title(title)
    return ax


def plot_tie_model(fig: Figure, model: TieModel, *, title: str = "",
                   entropies: Mapping[str, float] | None = None, cmap: str = "viridis") -> Figure:
    """Strong and absent tie histograms side by side on ``fig`` (paper Fig. p-ties, one dataset).

    Args:
        fig: an (empty) figure; two polar axes are added to it.
        model: the tie model.
        title: figure title (e.g. the dataset name).
        entropies: optional ``{"strong": H_S, "absent": H_A}`` normalised entropies
            (paper Fig. Entropies), shown in the panel titles.
        cmap: colour map.
    Returns:
        ``fig``.
    """
    ent = dict(entropies or {})
    for i, (kind, density, n) in enumerate((("strong", model.strong, model.n_strong),
                                            ("absent", model.absent, model.n_absent))):
        ax = fig.add_subplot(1, 2, i + 1, projection="polar")
        label = f"{kind} ties (n = {n})"
        if kind in ent:
            label += f"\nentropy {ent[kind]:.3f}"
        plot_tie_histogram(ax, density, model.r_edges, model.theta_edges, title=label, cmap=cmap)
    if title:
        fig.suptitle(title)
    return fig
