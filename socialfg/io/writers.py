"""Result writers of a smoothed recording (``socialfg smooth``): the files a user opens.

Every file is written atomically (a temporary sibling renamed over the target), so an interrupted
run never leaves a half-written file where a finished one is expected.

- ``tracks.parquet``: one row per (scan, track): ``scan_index`` (0-based), ``t`` (s), ``track_id``,
  ``x``, ``y`` (m, world = odometry frame), ``vx``, ``vy`` (m/s), the covariance ``cov_xx``,
  ``cov_xy``, ``cov_yy`` (m²) and ``cov_vxvx``, ``cov_vyvy`` (m²/s²), and ``state``: ``seen``
  (detected at that scan), ``bridged`` (not detected, between two detections: hindsight),
  ``coasting`` (not detected, predicted).
- ``tracks.txt``: the same tracks, MOTChallenge-style (:mod:`socialfg.tracking.io`; frame =
  scan_index + 1).
- ``hypotheses.parquet``: the imputed people only, one row per (scan, hypothesis rank, virtual agent).
- ``occupancy.npz``: q(x) per imputed scan (``q`` (J, H, W) float32, ``origin`` (J, 2) m,
  ``cells_per_m``, ``scan_index`` (J,), ``t`` (J,)).
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from socialfg.atomic import atomic_path  # noqa: F401  (re-exported)
from socialfg.types import Hypothesis, OccupancyGrid, Tracks, TrackStatus

STATE_NAMES = {TrackStatus.CONFIRMED: "seen", TrackStatus.BRIDGED: "bridged", TrackStatus.COASTING: "coasting",
               TrackStatus.TENTATIVE: "tentative"}
TRACK_COLUMNS = ("scan_index", "t", "track_id", "x", "y", "vx", "vy", "cov_xx", "cov_xy", "cov_yy",
                 "cov_vxvx", "cov_vyvy", "state")
HYPOTHESIS_COLUMNS = ("scan_index", "t", "rank", "h", "virtual", "x", "y", "vx", "vy", "cov_xx", "cov_xy",
                      "cov_yy", "error")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def write_json(path: str | Path, data: Any) -> Path:
    """JSON (indent 2, numpy scalars and arrays as numbers and lists), atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default, allow_nan=True) + "\n")
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """A text file (UTF-8), atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_csv(path: str | Path, rows: list[dict[str, Any]], columns: list[str]) -> Path:
    """``rows`` as CSV with ``columns``, atomically."""
    import csv

    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=columns)
            w.writeheader()
            w.writerows(rows)
    return Path(path)


def write_table(path: str | Path, columns: dict[str, Any]) -> Path:
    """A Parquet file from equal-length columns, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(pa.table({k: np.asarray(v) for k, v in columns.items()}), tmp)
    return Path(path)


def tracks_columns(tracks: Sequence[Tracks]) -> dict[str, np.ndarray]:
    """Columns :data:`TRACK_COLUMNS` of one :class:`Tracks` per scan (scan_index = position)."""
    n = np.array([len(tr) for tr in tracks], dtype=np.int64)
    cov = np.concatenate([tr.cov for tr in tracks]) if len(tracks) else np.zeros((0, 4, 4))
    cat = lambda get, w: np.concatenate([get(tr) for tr in tracks]) if len(tracks) else np.zeros((0, w))  # noqa: E731
    pos, vel = cat(lambda tr: tr.pos, 2), cat(lambda tr: tr.vel, 2)
    status = np.concatenate([tr.status for tr in tracks]) if len(tracks) else np.zeros(0, np.int8)
    return {
        "scan_index": np.repeat(np.arange(len(tracks), dtype=np.int64), n),
        "t": np.repeat(np.array([tr.t for tr in tracks], dtype=np.float64), n),
        "track_id": (np.concatenate([tr.track_id for tr in tracks]) if len(tracks) else np.zeros(0, np.int64)),
        "x": pos[:, 0], "y": pos[:, 1], "vx": vel[:, 0], "vy": vel[:, 1],
        "cov_xx": cov[:, 0, 0], "cov_xy": cov[:, 0, 1], "cov_yy": cov[:, 1, 1],
        "cov_vxvx": cov[:, 2, 2], "cov_vyvy": cov[:, 3, 3],
        "state": np.array([STATE_NAMES.get(int(s), "unknown") for s in status], dtype=object),
    }


def write_tracks(out_dir: str | Path, tracks: Sequence[Tracks], *, name: str = "tracks") -> list[Path]:
    """``OUT/<name>.parquet`` and ``OUT/<name>.txt`` (MOTChallenge-style) of one Tracks per scan."""
    from socialfg.tracking.io import write_mot_tracks

    out = Path(out_dir)
    p = write_table(out / f"{name}.parquet", tracks_columns(tracks))
    m = write_mot_tracks(out / f"{name}.txt", tracks, frames=range(1, len(tracks) + 1))
    return [p, m]


def hypotheses_columns(scan_index: Sequence[int], t: Sequence[float],
                       hypotheses: Sequence[Sequence[Hypothesis]]) -> dict[str, np.ndarray]:
    """Columns :data:`HYPOTHESIS_COLUMNS`: every virtual agent of every hypothesis of every imputed scan."""
    cols: dict[str, list] = {k: [] for k in HYPOTHESIS_COLUMNS}
    for j, tj, hyps in zip(scan_index, t, hypotheses):
        for rank, h in enumerate(hyps):
            v = len(h)
            if v == 0:
                continue
            cols["scan_index"].append(np.full(v, int(j)))
            cols["t"].append(np.full(v, float(tj)))
            cols["rank"].append(np.full(v, rank))
            cols["h"].append(np.full(v, h.h))
            cols["virtual"].append(np.arange(v))
            cols["x"].append(h.pos[:, 0])
            cols["y"].append(h.pos[:, 1])
            cols["vx"].append(h.vel[:, 0])
            cols["vy"].append(h.vel[:, 1])
            cols["cov_xx"].append(h.cov[:, 0, 0])
            cols["cov_xy"].append(h.cov[:, 0, 1])
            cols["cov_yy"].append(h.cov[:, 1, 1])
            cols["error"].append(np.full(v, h.error))
    ints = {"scan_index", "rank", "h", "virtual"}
    return {k: (np.concatenate(v) if v else np.zeros(0, np.int64 if k in ints else np.float64)).astype(
        np.int64 if k in ints else np.float64) for k, v in cols.items()}


def write_hypotheses(path: str | Path, scan_index: Sequence[int], t: Sequence[float],
                     hypotheses: Sequence[Sequence[Hypothesis]]) -> Path:
    """``hypotheses.parquet``: the imputed people only (:func:`hypotheses_columns`)."""
    return write_table(path, hypotheses_columns(scan_index, t, hypotheses))


def write_occupancy(path: str | Path, scan_index: Sequence[int], t: Sequence[float],
                    occupancy: Sequence[OccupancyGrid]) -> Path:
    """``occupancy.npz``: q(x) of every imputed scan (module docstring)."""
    shapes = {o.grid.shape for o in occupancy}
    if len(shapes) > 1:
        raise ValueError(f"write_occupancy: grids of different shapes {sorted(shapes)}")
    shape = shapes.pop() if shapes else (0, 0)
    q = np.stack([o.q.astype(np.float32) for o in occupancy]) if occupancy else np.zeros((0, *shape), np.float32)
    origin = np.array([o.grid.origin for o in occupancy]).reshape(-1, 2)
    cpm = float(occupancy[0].grid.cells_per_m) if occupancy else 0.0
    with atomic_path(path, ".npz") as tmp:
        np.savez_compressed(tmp, q=q, origin=origin, cells_per_m=cpm,
                            scan_index=np.asarray(scan_index, dtype=np.int64), t=np.asarray(t, dtype=np.float64))
    return Path(path)
