"""Generic CSV loader with OpenTraj column names (``frame_id, agent_id, pos_x, pos_y``, ...)."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from socialfg.data._table import as_int, data_line_numbers, finish, load_numeric, read_text
from socialfg.errors import DataFormatError, InputError
from socialfg.types import Trajectories

logger = logging.getLogger(__name__)

REQUIRED = ("frame_id", "agent_id", "pos_x", "pos_y")
OPTIONAL = ("vel_x", "vel_y", "timestamp")
DEFAULT_FPS = 1.0


def load_csv(path: str | Path, *, fps: float | None = None) -> Trajectories:
    """Read a comma-separated table whose first line names the columns.

    Required columns: ``frame_id, agent_id, pos_x, pos_y`` (metres); optional ``vel_x, vel_y``
    (m/s; both or neither) and ``timestamp`` (s); other columns are ignored.

    Choice (frame rate): ``fps`` if given; else, with ``timestamp``,
    ``fps = median(frame step) / median(time step)`` over consecutive rows of each agent; else 1.0
    with a warning. ``t`` is always ``frame_id / fps`` (the table contract), so a timestamp offset
    is not kept. Without ``vel_x, vel_y`` velocities are finite differences. Rows may come in any
    order (e.g. grouped by agent, or interleaved); they are sorted by (frame_id, agent_id)
    (:func:`~socialfg.data._table.finish`).

    Args:
        path: the CSV file.
        fps: frames per second of ``frame_id``; overrides the timestamps.
    Returns:
        Trajectories.
    Raises:
        DataFormatError: missing/empty file, a header without rows, a missing required column,
            truncated rows, non-numeric or non-finite values, duplicate (frame, agent) rows (naming
            both lines), |pos_x| or |pos_y| beyond :data:`~socialfg.data._table.MAX_ABS_COORD_M`,
            inconsistent timestamps.
        InputError: ``fps`` not > 0.
    """
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise InputError(f"load_csv: expected fps > 0, found {fps}")
    p = Path(path)
    text = read_text(p, layout="CSV with a header naming " + ", ".join(REQUIRED))
    header = [h.strip().strip('"') for h in text.splitlines()[0].split(",")]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise DataFormatError(f"{p}: line 1: expected header columns {', '.join(REQUIRED)}, "
                              f"missing {', '.join(missing)} (found {', '.join(header)})")
    has_vel = "vel_x" in header and "vel_y" in header
    if ("vel_x" in header) != ("vel_y" in header):
        raise DataFormatError(f"{p}: line 1: expected both vel_x and vel_y or neither, found only one")
    names = list(REQUIRED) + (["vel_x", "vel_y"] if has_vel else []) + (["timestamp"] if "timestamp" in header else [])
    cols = [header.index(c) for c in names]
    data = load_numeric(p, text, header, delimiter=",", skip_lines=1, usecols=cols)
    get = {c: data[:, k] for k, c in enumerate(names)}
    frame = as_int(p, get["frame_id"], field="frame_id", text=text, skip_lines=1)
    agent = as_int(p, get["agent_id"], field="agent_id", text=text, skip_lines=1)
    if fps is None:
        fps = _csv_fps(p, frame, agent, get.get("timestamp"))
    pos = np.stack([get["pos_x"], get["pos_y"]], axis=1)
    vel = np.stack([get["vel_x"], get["vel_y"]], axis=1) if has_vel else None
    return finish(p, frame, agent, pos, vel, fps, f"csv:{p}", lines=data_line_numbers(text, skip_lines=1),
                  fields=("pos_x", "pos_y"))


def _csv_fps(path: Path, frame: np.ndarray, agent: np.ndarray, ts: np.ndarray | None) -> float:
    if ts is None:
        logger.warning("%s: no timestamp column and no fps given; assuming %g fps", path, DEFAULT_FPS)
        return DEFAULT_FPS
    o = np.lexsort((frame, agent))
    same = agent[o][1:] == agent[o][:-1]
    df, dt = np.diff(frame[o])[same], np.diff(ts[o])[same]
    if df.size == 0:  # every agent seen once: use the frame clock as a whole
        uf, first = np.unique(frame, return_index=True)
        df, dt = np.diff(uf), np.diff(ts[first])
    ok = df > 0
    if not np.any(ok) or np.median(dt[ok]) <= 0:
        raise DataFormatError(f"{path}: cannot infer fps from 'timestamp': expected times increasing with "
                              f"frame_id, found median step {np.median(dt[ok]) if np.any(ok) else 'n/a'}")
    return float(np.median(df[ok]) / np.median(dt[ok]))
