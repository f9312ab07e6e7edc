"""ETH / BIWI Walking Pedestrians loader (``obsmat.txt``, metres, 2.5 Hz annotations)."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from socialfg.data._table import as_int, data_line_numbers, finish, load_numeric, read_text
from socialfg.errors import DataFormatError
from socialfg.types import Trajectories

logger = logging.getLogger(__name__)

ETH_COLUMNS = ("frame", "ped", "x", "z", "y", "vx", "vz", "vy")
ANNOTATION_HZ = 2.5  # ETH/BIWI annotate every 0.4 s


def load_eth(path: str | Path) -> Trajectories:
    """Read an ETH ``obsmat.txt``: ``frame ped x z y vx vz vy`` (m, m/s; z columns unused).

    Positions are (x, y) and velocities (vx, vy) as given by the dataset authors; frame numbers are
    kept, ``t = frame / fps``. Rows may come in any order: they are sorted by (frame, ped)
    (:func:`~socialfg.data._table.finish`), so an interleaved file gives the table of the sorted one.

    Choice: ``fps`` = (most common frame step inside a track) x 2.5 Hz, which is OpenTraj's "first
    frame-id difference x 2.5" on clean files (15 for seq_eth, 25 for seq_hotel) but is not fooled
    by a file that starts with an annotation gap.

    Args:
        path: the ``obsmat.txt`` file.
    Returns:
        Trajectories in metres, world frame of the dataset.
    Raises:
        DataFormatError: missing/empty file, a row without 8 numbers, NaN/inf, non-integer ids,
            duplicate (frame, ped) rows (naming both lines), |x| or |y| beyond
            :data:`~socialfg.data._table.MAX_ABS_COORD_M`, or no frame step to infer the rate from.
    """
    p = Path(path)
    text = read_text(p, layout="8 columns: " + " ".join(ETH_COLUMNS))
    data = load_numeric(p, text, ETH_COLUMNS)
    frame = as_int(p, data[:, 0], field="frame", text=text)
    ped = as_int(p, data[:, 1], field="ped", text=text)
    fps = _eth_fps(p, frame, ped)
    lines = data_line_numbers(text)
    return finish(p, frame, ped, data[:, [2, 4]], data[:, [5, 7]], fps, f"eth:{p}", lines=lines, fields=("x", "y"))


def _eth_fps(path: Path, frame: np.ndarray, ped: np.ndarray) -> float:
    order = np.lexsort((frame, ped))
    f, a = frame[order], ped[order]
    steps = np.diff(f)[(a[1:] == a[:-1])]
    steps = steps[steps > 0]
    if steps.size == 0:
        uf = np.unique(frame)
        steps = np.diff(uf)
    if steps.size == 0:
        raise DataFormatError(f"{path}: cannot infer the frame rate: expected at least two frames, found one")
    vals, counts = np.unique(steps, return_counts=True)
    step = int(vals[np.argmax(counts)])
    return step * ANNOTATION_HZ
