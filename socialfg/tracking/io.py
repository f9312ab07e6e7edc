"""Track output files: MOTChallenge-style text and Parquet, both written atomically.

**MOT text** (one line per track per frame, comma-separated, no header)::

    frame,id,bb_left,bb_top,bb_width,bb_height,conf,x,y,z

Choice: our tracks are points in a metric world frame, not image boxes, so the "box" is a
:data:`MOT_BOX_M` (0.5 m) square centred on the track's world position, in metres:
``bb_left = x - 0.25``, ``bb_top = y - 0.25`` (the box's lower-left corner in the world frame,
y up), ``bb_width = bb_height = 0.5``; ``conf`` encodes the status (1 = confirmed, 0.5 = coasting, 0.4 = bridged (offline),
0.25 = tentative); ``x, y`` are the world position in metres (6 decimals) and ``z = -1``
(MOTChallenge's "unused"). ``frame`` and ``id`` are written as given (the tracker's ids start at
1; pass 1-based frames for MOTChallenge tools).

**Parquet** columns: ``frame`` int64, ``t`` float64 s, ``track_id`` int64, ``x``, ``y`` float64 m
(world), ``vx``, ``vy`` float64 m/s, ``status`` int8 (:class:`socialfg.types.TrackStatus`).

Both writers go through a temporary file in the target folder and :func:`os.replace`, so a crash
never leaves a half-written file under the final name.
"""
from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from socialfg.atomic import atomic_path
from socialfg.errors import DataFormatError, InputError
from socialfg.types import Tracks, TrackStatus

logger = logging.getLogger(__name__)

#: Side of the square box written around each track position in MOT text, metres.
MOT_BOX_M = 0.5
#: MOT ``conf`` value per :class:`TrackStatus`.
MOT_CONF = {TrackStatus.CONFIRMED: 1.0, TrackStatus.COASTING: 0.5, TrackStatus.BRIDGED: 0.4, TrackStatus.TENTATIVE: 0.25}
MOT_COLUMNS = ("frame", "id", "bb_left", "bb_top", "bb_width", "bb_height", "conf", "x", "y", "z")
PARQUET_COLUMNS = ("frame", "t", "track_id", "x", "y", "vx", "vy", "status")


def tracks_table(tracks: Sequence[Tracks], *, frames: Sequence[int] | None = None) -> dict[str, np.ndarray]:
    """Stack a sequence of per-frame :class:`Tracks` into columns (the Parquet layout).

    Args:
        tracks: one ``Tracks`` per frame, in time order.
        frames: the frame number of each; default ``1, 2, ...`` (MOTChallenge numbering).
    Returns:
        Columns :data:`PARQUET_COLUMNS` as numpy arrays of equal length.
    Raises:
        InputError: ``frames`` of another length than ``tracks``.
    """
    if frames is None:
        frames = range(1, len(tracks) + 1)
    frames = np.asarray(frames, dtype=np.int64).reshape(-1)
    if len(frames) != len(tracks):
        raise InputError(f"tracks_table: {len(tracks)} Tracks but {len(frames)} frame numbers")
    counts = np.array([len(tr) for tr in tracks], dtype=np.int64)

    def cat(get, dtype, width=None):
        parts = [np.asarray(get(tr), dtype=dtype) for tr in tracks]
        if not parts:
            return np.zeros((0,) if width is None else (0, width), dtype=dtype)
        return np.concatenate(parts)

    pos = cat(lambda tr: tr.pos, np.float64, 2)
    vel = cat(lambda tr: tr.vel, np.float64, 2)
    return {
        "frame": np.repeat(frames, counts),
        "t": np.repeat(np.array([tr.t for tr in tracks], dtype=np.float64), counts),
        "track_id": cat(lambda tr: tr.track_id, np.int64),
        "x": pos[:, 0].copy(), "y": pos[:, 1].copy(),
        "vx": vel[:, 0].copy(), "vy": vel[:, 1].copy(),
        "status": cat(lambda tr: tr.status, np.int8),
    }


def write_mot_tracks(path: str | Path, tracks: Sequence[Tracks], *,
                     frames: Sequence[int] | None = None) -> Path:
    """Write tracks as MOTChallenge-style text (layout in the module docstring), atomically.

    Args:
        path: the ``.txt`` file to write.
        tracks: one ``Tracks`` per frame.
        frames: frame numbers (default ``1, 2, ...``).
    Returns:
        ``path``.
    """
    path = Path(path)
    tab = tracks_table(tracks, frames=frames)
    conf = np.full(len(tab["status"]), MOT_CONF[TrackStatus.CONFIRMED])
    for code, value in MOT_CONF.items():
        conf[tab["status"] == code] = value
    return write_mot_rows(path, tab["frame"], tab["track_id"], np.column_stack([tab["x"], tab["y"]]), conf)


def write_mot_rows(path: str | Path, frame: np.ndarray, track_id: np.ndarray, pos: np.ndarray,
                   conf: np.ndarray) -> Path:
    """Write MOT text (layout in the module docstring) from flat columns, atomically.

    Args:
        path: the ``.txt`` file to write.
        frame, track_id: (n,) int frame numbers and track ids.
        pos: (n, 2) float world positions, metres.
        conf: (n,) float ``conf`` values (see :data:`MOT_CONF`).
    Returns:
        ``path``.
    """
    path = Path(path)
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    h = MOT_BOX_M / 2
    lines = [
        f"{int(f)},{int(i)},{x - h:.6f},{y - h:.6f},{MOT_BOX_M:g},{MOT_BOX_M:g},{c:g},{x:.6f},{y:.6f},-1"
        for f, i, x, y, c in zip(np.asarray(frame).tolist(), np.asarray(track_id).tolist(), pos[:, 0].tolist(),
                                 pos[:, 1].tolist(), np.asarray(conf, dtype=np.float64).tolist())
    ]
    with atomic_path(path) as tmp:
        tmp.write_text("".join(line + "\n" for line in lines))
    return path


def read_mot_tracks(path: str | Path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_mot_tracks` (or any 10-column MOT-style text).

    Returns:
        Columns :data:`MOT_COLUMNS` (``frame``, ``id`` int64, the rest float64) plus ``status``
        int8 decoded from ``conf``.
    Raises:
        DataFormatError: unreadable file, a line without 10 numeric fields, or an unknown ``conf``.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot read MOT tracks ({exc.strerror})") from exc
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != len(MOT_COLUMNS):
            raise DataFormatError(f"{path}, line {n}: expected {len(MOT_COLUMNS)} comma-separated "
                                  f"fields ({','.join(MOT_COLUMNS)}), found {len(fields)}")
        try:
            rows.append([float(v) for v in fields])
        except ValueError as exc:
            raise DataFormatError(f"{path}, line {n}: non-numeric field ({exc})") from exc
    arr = np.array(rows, dtype=np.float64).reshape(-1, len(MOT_COLUMNS))
    out = {name: arr[:, k].copy() for k, name in enumerate(MOT_COLUMNS)}
    out["frame"] = out["frame"].astype(np.int64)
    out["id"] = out["id"].astype(np.int64)
    status = np.full(len(arr), -1, dtype=np.int8)
    for code, value in MOT_CONF.items():
        status[np.isclose(out["conf"], value)] = code
    if np.any(status < 0):
        bad = int(np.flatnonzero(status < 0)[0])
        raise DataFormatError(f"{path}, row {bad + 1}: conf {out['conf'][bad]} is none of "
                              f"{sorted(MOT_CONF.values())}")
    out["status"] = status
    return out


_SCHEMA = pa.schema([("frame", pa.int64()), ("t", pa.float64()), ("track_id", pa.int64()),
                     ("x", pa.float64()), ("y", pa.float64()), ("vx", pa.float64()),
                     ("vy", pa.float64()), ("status", pa.int8())])


def write_parquet_tracks(path: str | Path, tracks: Sequence[Tracks], *,
                         frames: Sequence[int] | None = None) -> Path:
    """Write tracks as Parquet (columns :data:`PARQUET_COLUMNS`), atomically.

    Args:
        path: the ``.parquet`` file to write.
        tracks: one ``Tracks`` per frame.
        frames: frame numbers (default ``1, 2, ...``).
    Returns:
        ``path``.
    """
    path = Path(path)
    tab = tracks_table(tracks, frames=frames)
    table = pa.table({k: tab[k] for k in PARQUET_COLUMNS}, schema=_SCHEMA)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def read_parquet_tracks(path: str | Path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_parquet_tracks` into numpy columns.

    Raises:
        DataFormatError: unreadable file or missing columns.
    """
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise DataFormatError(f"{path}: cannot read Parquet tracks ({exc})") from exc
    missing = [c for c in PARQUET_COLUMNS if c not in table.column_names]
    if missing:
        raise DataFormatError(f"{path}: missing columns {missing}; expected {list(PARQUET_COLUMNS)}")
    return {c: table.column(c).to_numpy() for c in PARQUET_COLUMNS}
