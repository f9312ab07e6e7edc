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
WALL_BIN_M = 0.5  # x-bins in which the corridor section is detected
WALL_TOLERANCE_M = 0.2  # a head marker this far beyond a wall still counts as inside (body radius)
WALL_INSIDE_FRACTION = 0.99  # a bin belongs to the walled section if this many of its rows are inside
WALL_MIN_ROWS = 20  # bins with fewer rows are not judged
_NAME = re.compile(r"^(uo|bo)-(\d+)-(\d+)-(\d+)")


def load_hermes(path: str | Path) -> Trajectories:
    """Read a HERMES trajectory file, converting cm -> m and swapping axes.

    Raw Y runs along the corridor and X across it; as OpenTraj's ``load_bottleneck`` we set
    ``pos_x <- Y / 100`` and ``pos_y <- X / 100`` so the corridor lies along x and its cross-section
    spans ``y in [0, b_corridor]``. Z (head height) is not used. Velocities by finite differences.
    Rows may come in any order; they are sorted by (FRAME, ID) (:func:`~socialfg.data._table.finish`).

    Args:
        path: a ``uo-*.txt`` or ``bo-*.txt`` file.
    Returns:
        Trajectories in metres at 16 fps.
    Raises:
        DataFormatError: missing/empty file, rows without 5 numbers, NaN/inf, non-integer ids,
            duplicate (frame, ID) rows (naming both lines), a coordinate beyond
            :data:`~socialfg.data._table.MAX_ABS_COORD_M` once in metres.
    """
    p = Path(path)
    text = read_text(p, layout="5 columns: " + " ".join(HERMES_COLUMNS) + " (cm)")
    data = load_numeric(p, text, HERMES_COLUMNS)
    ped = as_int(p, data[:, 0], field="ID", text=text)
    frame = as_int(p, data[:, 1], field="FRAME", text=text)
    pos = np.stack([data[:, 3], data[:, 2]], axis=1) / CM_PER_M
    return finish(p, frame, ped, pos, None, HERMES_FPS, f"hermes:{p}", lines=data_line_numbers(text),
                  fields=("Y", "X"))  # the axis swap: pos_x comes from Y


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

    Choice: the files do not give the length of the walled section, so it is measured from the
    data: x is cut into 0.5 m bins, and the walls span the longest contiguous run of bins, around the
    median x, in which >= 99 % of the rows lie within the walls (0.2 m tolerance for the body
    radius). Outside it people enter and leave through open space (for bo-360-075-075 this gives
    x in [-4.5, 4.5] m, the paper's configuration). If no bin qualifies, the walls span the whole x
    range of the data. (The simpler "1st..99th percentile of x +- 0.5 m" would put about 10 % of
    the bi-directional rows inside the walls, where people fan out at the ends.)

    Args:
        path: the HERMES file (its name gives the corridor width).
        traj: its trajectories (they give the wall length).
    Returns:
        Obstacles with 2 segments, metres, world frame.
    Raises:
        DataFormatError: a file name without the corridor width, or an empty table.
    """
    b = corridor_width_m(path)
    if len(traj) == 0:
        raise DataFormatError(f"{path}: no trajectory rows to size the corridor walls from")
    x, y = traj.pos[:, 0], traj.pos[:, 1]
    inside = (y >= -WALL_TOLERANCE_M) & (y <= b + WALL_TOLERANCE_M)
    lo = np.floor(x.min() / WALL_BIN_M) * WALL_BIN_M
    k = np.floor((x - lo) / WALL_BIN_M).astype(np.int64)
    n = np.bincount(k)
    n_in = np.bincount(k, weights=inside)
    good = (n >= WALL_MIN_ROWS) & (n_in >= WALL_INSIDE_FRACTION * np.maximum(n, 1))
    c = int(np.floor((np.median(x) - lo) / WALL_BIN_M))
    if not good[c]:
        logger.warning("%s: no walled corridor section found in the data; walls span all x", path)
        x0, x1 = float(x.min()), float(x.max())
    else:
        i0, i1 = c, c
        while i0 > 0 and good[i0 - 1]:
            i0 -= 1
        while i1 + 1 < len(good) and good[i1 + 1]:
            i1 += 1
        x0, x1 = lo + i0 * WALL_BIN_M, lo + (i1 + 1) * WALL_BIN_M
    return Obstacles(np.array([[[x0, 0.0], [x1, 0.0]], [[x0, b], [x1, b]]]))
