"""socialfg.plotting: figures of every stage (the only package that imports matplotlib).

Each ``plot_*`` function draws on a given ``Axes`` (or ``Figure``) and returns it; nothing here
calls ``pyplot``, picks a backend or shows a window (entry points choose Agg). Writers save
atomically (temp file, then ``os.replace``).
"""
from socialfg.plotting.occupancy import plot_hypothesis, plot_kde, plot_occupancy
from socialfg.plotting.report import (
    OCCLUSION_CLASSES,
    can_write_gif,
    new_figure,
    plot_mse_per_robot,
    plot_mse_table,
    plot_occlusion_bars,
    save_figure,
    write_gif,
    write_report_figure,
)
from socialfg.plotting.scene import grid_extent, plot_robot_view
from socialfg.plotting.ties import plot_tie_histogram, plot_tie_model

__all__ = [
    "OCCLUSION_CLASSES",
    "can_write_gif",
    "grid_extent",
    "new_figure",
    "plot_hypothesis",
    "plot_kde",
    "plot_mse_per_robot",
    "plot_mse_table",
    "plot_occlusion_bars",
    "plot_occupancy",
    "plot_robot_view",
    "plot_tie_histogram",
    "plot_tie_model",
    "save_figure",
    "write_gif",
    "write_report_figure",
]
