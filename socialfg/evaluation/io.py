"""Write evaluation results: ``summary.json``, ``frames.parquet``, ``config.json``, CSV tables (all atomic).

JSON and CSV are the writers of :mod:`socialfg.io.writers` (one implementation for every command)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from socialfg.atomic import atomic_path
from socialfg.io.writers import write_csv, write_json  # noqa: F401  (re-exported)


def write_rows_parquet(path: Path, rows: list[dict[str, Any]]) -> Path:
    """One row per (robot, frame, method, hypothesis) as Parquet, written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols: dict[str, list] = {}
    for r in rows:
        for k in r:
            cols.setdefault(k, [])
    for r in rows:
        for k in cols:
            cols[k].append(r.get(k))
    table = pa.table(cols) if rows else pa.table({"robot": pa.array([], pa.int64())})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path
