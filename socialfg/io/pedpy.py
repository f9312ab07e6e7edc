"""Export tracks (or any per-scan positions) to PedPy (PedestrianDynamics/PedPy).

Two sinks for a track table (columns ``scan_index``, ``track_id``, ``x``, ``y``; e.g. the robot's
tracks or imputed people over a recording):

* :func:`to_pedpy` builds a ``pedpy.TrajectoryData`` in memory (``id``, ``frame``, ``x``, ``y`` in
  metres, plus the ``point`` column PedPy adds), ready for PedPy's ``methods`` (speeds, densities,
  Voronoi cells).
* :func:`write_pedpy_txt` writes PedPy's plain-text trajectory format, the one
  ``pedpy.load_trajectory_from_txt`` reads: ``#`` comment lines holding the frame rate
  (``# framerate: <fps>``) and the unit (``in meters``), then one whitespace-separated row
  ``ID FR X Y Z`` per track per frame, metres, world frame (``Z = 0``).

PedPy is optional (``pip install 'socialfg[pedpy]'``): it is imported inside :func:`to_pedpy` only;
:func:`write_pedpy_txt` writes plain text and needs neither PedPy nor pandas.

Choice: PedPy's ``frame`` is our 0-based ``scan_index`` as given (PedPy accepts any integer frames;
time = frame / frame_rate). Rows are sorted by (frame, id). A table PedPy could not use (no rows,
a repeated (track_id, scan_index) pair, non-finite positions) is refused with ``InputError``
instead of being written as a file PedPy rejects or misreads later.
"""
from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from socialfg.atomic import atomic_path
from socialfg.errors import InputError, ShapeError

if TYPE_CHECKING:
    import pedpy

logger = logging.getLogger(__name__)

#: The columns a table must have (extra columns are ignored).
REQUIRED_COLUMNS = ("scan_index", "track_id", "x", "y")
#: Raised (as ``InputError``) by :func:`to_pedpy` when PedPy is not installed.
PEDPY_MISSING = "PedPy export needs the optional dependency: pip install 'socialfg[pedpy]'"


def _pedpy():
    """The ``pedpy`` module; ``InputError`` with the install hint when it is missing."""
    try:
        import pedpy
    except ImportError as exc:
        raise InputError(PEDPY_MISSING) from exc
    return pedpy


def _int_column(name: str, values: Any) -> NDArray[np.int64]:
    a = np.asarray(values).reshape(-1)
    if a.dtype.kind in "iu":
        return a.astype(np.int64)
    if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
        return a.astype(np.int64)
    raise ShapeError(f"PedPy export: column {name!r} must hold integers, found dtype {a.dtype}")


def _check_frame_rate(frame_rate: float) -> float:
    fr = float(frame_rate)
    if not (math.isfinite(fr) and fr > 0):
        raise InputError("PedPy export: frame_rate must be a positive number of frames per second, "
                         f"found {frame_rate}")
    return fr


def _columns(table: Mapping[str, Any]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Checked ``(id, frame, x, y)`` sorted by (frame, id).

    Args:
        table: a mapping of columns (dict of arrays or a pandas DataFrame).
    Returns:
        id (N,) int64, frame (N,) int64, x (N,) float64 m, y (N,) float64 m, world frame.
    Raises:
        InputError: a missing column, no rows, or a repeated (track_id, scan_index) pair.
        ShapeError: columns of different lengths, non-integer ids/frames, a negative
            scan_index, non-finite positions.
    """
    missing = [c for c in REQUIRED_COLUMNS if c not in table]
    if missing:
        found = list(table.keys()) if hasattr(table, "keys") else "?"
        raise InputError(f"PedPy export: table lacks column(s) {missing}; "
                         f"expected {list(REQUIRED_COLUMNS)}, found {found}")
    frame = _int_column("scan_index", table["scan_index"])
    ids = _int_column("track_id", table["track_id"])
    x = np.asarray(table["x"], dtype=np.float64).reshape(-1)
    y = np.asarray(table["y"], dtype=np.float64).reshape(-1)
    n = len(frame)
    lengths = {"scan_index": n, "track_id": len(ids), "x": len(x), "y": len(y)}
    if len(set(lengths.values())) != 1:
        raise ShapeError(f"PedPy export: columns of different lengths {lengths}")
    if n == 0:
        raise InputError("PedPy export: the table has no rows (PedPy cannot load an empty trajectory)")
    if np.any(frame < 0):
        raise ShapeError(f"PedPy export: scan_index must be >= 0, found {int(frame.min())}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ShapeError("PedPy export: x / y contain NaN or inf")
    order = np.lexsort((ids, frame))
    ids, frame, x, y = ids[order], frame[order], x[order], y[order]
    dup = (np.diff(frame) == 0) & (np.diff(ids) == 0)
    if np.any(dup):
        k = int(np.flatnonzero(dup)[0])
        raise InputError(f"PedPy export: track {int(ids[k])} appears twice in scan {int(frame[k])}; "
                         "expected one row per (track_id, scan_index)")
    return ids, frame, x, y


def to_pedpy(table: Mapping[str, Any], *, frame_rate: float) -> "pedpy.TrajectoryData":
    """A ``pedpy.TrajectoryData`` of a track table.

    Args:
        table: columns (a dict of numpy arrays or a pandas DataFrame; extra columns ignored):
            scan_index (N,) int, 0-based scan number -> PedPy ``frame``;
            track_id (N,) int -> PedPy ``id``;
            x, y (N,) float64, metres, world frame.
        frame_rate: scans per second (PedPy's ``frame_rate``).
    Returns:
        ``TrajectoryData`` whose ``data`` has columns ``id``, ``frame`` (int64), ``x``, ``y``
        (float64, metres) and PedPy's ``point``, sorted by (frame, id), index 0..N-1.
    Raises:
        InputError: PedPy is not installed (the message says how to install it), a bad table
            (see :func:`write_pedpy_txt`) or a non-positive ``frame_rate``.
    """
    pp = _pedpy()
    import pandas as pd

    fr = _check_frame_rate(frame_rate)
    ids, frame, x, y = _columns(table)
    df = pd.DataFrame({"id": ids, "frame": frame, "x": x, "y": y})
    return pp.TrajectoryData(data=df, frame_rate=fr)


def _header(frame_rate: float) -> str:
    # PedPy's loader reads the first number on a "#" line containing "framerate" and takes the
    # unit from "in meters" ("in m"); no other header line may mention either (or "in cm").
    return (
        "# description: tracks exported by socialfg\n"
        f"# framerate: {frame_rate!r}\n"
        "# ID: the track id\n"
        "# FR: the frame, the 0-based scan index\n"
        "# X,Y,Z: the position (in meters), world frame; Z is always 0\n"
        "# ID\tFR\tX\tY\tZ\n"
    )


def write_pedpy_txt(path: str | os.PathLike, table: Mapping[str, Any], *, frame_rate: float) -> Path:
    """Write a track table in PedPy's text trajectory format, atomically.

    The file goes to a temporary file in the target folder first and is renamed over ``path``
    only when complete, so a reader never sees half a file and a failure leaves no temp file.
    Coordinates are written with Python's shortest round-trip ``repr``, so
    ``pedpy.load_trajectory_from_txt`` gives back exactly the input floats.

    Args:
        path: output file (``.txt`` by convention); parent folders are created.
        table: columns scan_index (N,) int (0-based), track_id (N,) int, x, y (N,) float64,
            metres, world frame (a dict of numpy arrays or a pandas DataFrame).
        frame_rate: scans per second, written as ``# framerate:``.
    Returns:
        The path written.
    Raises:
        InputError: a missing column, no rows, a repeated (track_id, scan_index) pair or a
            non-positive ``frame_rate``.
        ShapeError: columns of different lengths, non-integer ids or scan indices, a negative
            scan index, non-finite positions.
    """
    fr = _check_frame_rate(frame_rate)
    ids, frame, x, y = _columns(table)
    body = "".join(f"{i}\t{f}\t{xv!r}\t{yv!r}\t0\n"
                   for i, f, xv, yv in zip(ids.tolist(), frame.tolist(), x.tolist(), y.tolist()))
    out = Path(path)
    with atomic_path(out) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(_header(fr))
        fh.write(body)
    logger.debug("wrote %d PedPy rows to %s", len(ids), out)
    return out
