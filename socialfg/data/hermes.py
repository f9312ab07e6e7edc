"""HERMES corridor experiments (Jülich 2009) loader: ``ID FRAME X Y Z`` in cm at 16 fps."""
from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from socialfg.data._table import as_int, data_line_numbers, finish, load_numeric, read_text
from socialfg.errors import DataFormatError
from socialfg.types import Obstacles, Trajectories

logger = logging.getLogger(__name__)

HERMES_COLUMNS = ("ID", "FRAME", "X", "Y", "Z")
HERMES_FPS = 16.0
CM_PER_M = 100.0
WALL_PERCENTILES = (1.0, 99.0)  # x-extent of the walls: this range of the data's x ...
WALL_MARGIN_M = 0.5  # ... widened by this much at both ends
_NAME = re.compile(r"^(uo|bo)-(\d+)-(\d+)-(\d+)")


def load_hermes(path: str | Path) -> Trajectories:
    """Read a HERMES trajectory file, converting cm -> m and swapping axes.

    Raw Y runs along the corridor and X across it; as OpenTraj's ``load_bottleneck`` we set
    ``pos_x <- Y / 100`` and ``pos_y <- X / 100`` so the corridor lies along x and its cross-section
    spans ``y in [0, b_corridor]``. Z (head height) is not used. Velocities by finite differences.

    Args:
        path: a ``uo-*.txt`` or ``bo-*.txt`` file.
    Returns:
        Trajectories in metres at 16 fps.
    Raises:
        DataFormatError: missing/empty file, rows without 5 numbers, NaN/inf, non-integer ids,
            duplicate (frame, ID) rows.
    """
    p = Path(path)
    text = read_text(p, layout="5 columns: " + " ".join(HERMES_COLUMNS) + " (cm)")
    data = load_numeric(p, text, HERMES_COLUMNS)
    ped = as_int(p, data[:, 0], field="ID", text=text)
    frame = as_int(p, data[:, 1], field="FRAME", text=text)
    pos = np.stack([data[:, 3], data[:, 2]], axis=1) / CM_PER_M
    return finish(p, frame, ped, pos, None, HERMES_FPS, f"hermes:{p}", lines=data_line_numbers(text))


def corridor_width_m(path: str | Path) -> float:
    """Corridor width from the file name: ``uo-<entr>-<corr>-<exit>`` or ``bo-<corr>-<left>-<right>`` (cm).

    Raises:
        DataFormatError: a name that matches neither pattern.
    """
    p = Path(path)
    m = _NAME.match(p.name)
    if m is None:
        raise DataFormatError(f"{p}: cannot read the corridor width from the file name "
                              f"(expected 'uo-<entrance>-<corridor>-<exit>' or 'bo-<corridor>-<left>-<right>' in cm)")
    kind, a, b, _ = m.groups()
    return (int(b) if kind == "uo" else int(a)) / CM_PER_M


def hermes_walls(path: str | Path, traj: Trajectories) -> Obstacles:
    """The two corridor walls ``y = 0`` and ``y = b_corridor`` (after the axis swap).

    Choice: the experiment files do not give the length of the measured section, so the walls span
    the 1st..99th percentile of the data's x, widened by 0.5 m at both ends (percentiles so that a
    few people wandering far beyond the entrance or exit do not stretch the walls). Beyond the walls
    people enter and leave the corridor through open space.

    Args:
        path: the HERMES file (its name gives the corridor width).
        traj: its trajectories (their x-extent gives the wall length).
    Returns:
        Obstacles with 2 segments, metres, world frame.
    Raises:
        DataFormatError: a file name without the corridor width, or an empty table.
    """
    b = corridor_width_m(path)
    if len(traj) == 0:
        raise DataFormatError(f"{path}: no trajectory rows to size the corridor walls from")
    x0, x1 = np.percentile(traj.pos[:, 0], WALL_PERCENTILES)
    x0, x1 = x0 - WALL_MARGIN_M, x1 + WALL_MARGIN_M
    return Obstacles(np.array([[[x0, 0.0], [x1, 0.0]], [[x0, b], [x1, b]]]))
