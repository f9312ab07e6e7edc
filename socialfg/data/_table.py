"""Shared parsing helpers for the loaders: read a file, parse a numeric table, finish a table.

Every failure becomes a one-line :class:`~socialfg.errors.DataFormatError` naming the file, the
line and the field where applicable, and what was expected versus found. The fast path is
:func:`numpy.loadtxt`; the slow line-by-line pass runs only to locate a bad line for the message.

Rows may come in any order (:func:`finish` sorts them); two rows for one (frame, agent) and
coordinates beyond :data:`MAX_ABS_COORD_M` are rejected.
"""
from __future__ import annotations

import errno
import io
import logging
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from socialfg.errors import DataFormatError
from socialfg.types import FloatArray, IntArray, Trajectories

logger = logging.getLogger(__name__)

# Largest |coordinate| (metres, after any unit conversion or homography) a recording may hold.
# The bundled recordings stay within 70 m of their origin (SDD hyang: 68 m) and no pedestrian
# recording of one site spans kilometres, so a value beyond 100 km is an outlier or a unit error
# (a row at 1e9 m made the walkable grid gigabytes, then a MemoryError). Geo-referenced files
# (UTM: eastings up to 8.3e5 m) must be shifted to a local origin first.
MAX_ABS_COORD_M = 1e5


def read_text(path: str | Path, *, layout: str) -> str:
    """The whole text of ``path``; missing, unreadable, binary or empty files raise.

    Args:
        path: file to read.
        layout: a short description of the expected content, quoted in the messages.
    Raises:
        DataFormatError: missing file, a directory, undecodable bytes, or no content.
    """
    p = Path(path)
    if not p.exists():
        raise missing_file(p, f" (expected {layout})")
    if p.is_dir():
        raise DataFormatError(f"{p}: is a directory, expected a file ({layout})")
    try:
        # utf-8-sig: a byte-order mark (spreadsheet exports) is not data; CRLF line ends are
        # folded by universal newlines
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"{p}: not a text file (byte {exc.start} is not UTF-8; expected {layout})") from exc
    except OSError as exc:
        raise DataFormatError(f"{p}: cannot read file ({exc.strerror})") from exc
    if not text.strip():
        raise DataFormatError(f"{p}: empty file (expected {layout})")
    return text


def missing_file(p: Path, expected: str = "") -> DataFormatError:
    """The error for a path that does not lead to a file: a symbolic link that does not resolve (a
    loop, or a dangling target) is named as such, not as a missing file."""
    if p.is_symlink():
        try:
            p.resolve(strict=True)
        except RuntimeError:  # Python < 3.13 raises RuntimeError on a loop
            return DataFormatError(f"{p}: a symbolic link loop{expected}")
        except OSError as exc:
            what = "a symbolic link loop" if exc.errno == errno.ELOOP else "a dangling symbolic link"
            return DataFormatError(f"{p}: {what}{expected}")
        return DataFormatError(f"{p}: a dangling symbolic link{expected}")
    return DataFormatError(f"{p}: file not found{expected}")


def _is_data(line: str) -> bool:
    s = line.strip()
    return bool(s) and not s.startswith("#")


def data_line_numbers(text: str, *, skip_lines: int = 0) -> IntArray:
    """(R,) int64 1-based line numbers of the data rows (non-blank, not ``#`` comments)."""
    lines = text.splitlines()
    return np.array([i + 1 for i, ln in enumerate(lines) if i >= skip_lines and _is_data(ln)], dtype=np.int64)


def parse_float(path: Path, token: str, *, line: int, field: str) -> float:
    """One finite float, or a ``DataFormatError`` naming file, line and field."""
    try:
        v = float(token)
    except ValueError as exc:
        raise DataFormatError(f"{path}: line {line}, field '{field}': expected a number, found {token!r}") from exc
    if not np.isfinite(v):
        raise DataFormatError(f"{path}: line {line}, field '{field}': expected a finite number, found {token!r}")
    return v


def scan_table(path: Path, text: str, columns: Sequence[str], *, delimiter: str | None = None,
               skip_lines: int = 0, usecols: Sequence[int] | None = None,
               strings: Sequence[int] = ()) -> tuple[FloatArray, list[list[str]]]:
    """Line-by-line parse: exact column count, numbers, finiteness; raises at the first bad line.

    Args:
        path: file name for the messages.
        text: file content.
        columns: names of every column (the expected count is ``len(columns)``).
        delimiter: ``None`` = any whitespace.
        skip_lines: header lines to skip.
        usecols: column indices to parse as floats (default: all not in ``strings``).
        strings: column indices returned as raw strings.
    Returns:
        ((R, len(usecols)) float64 values, per-row lists of the ``strings`` columns).
    Raises:
        DataFormatError: wrong column count ("truncated row"), non-numeric or non-finite value.
    """
    n = len(columns)
    use = list(usecols) if usecols is not None else [j for j in range(n) if j not in strings]
    rows: list[list[float]] = []
    strs: list[list[str]] = []
    for i, line in enumerate(text.splitlines()):
        if i < skip_lines or not _is_data(line):
            continue
        tok = line.strip().split(delimiter)
        if delimiter is not None:
            tok = [t.strip() for t in tok]
        if len(tok) != n:
            raise DataFormatError(f"{path}: line {i + 1}: expected {n} columns ({' '.join(columns)}), "
                                  f"found {len(tok)} (truncated or malformed row)")
        rows.append([parse_float(path, tok[j], line=i + 1, field=columns[j]) for j in use])
        strs.append([tok[j] for j in strings])
    if not rows:
        raise DataFormatError(f"{path}: no data rows (expected {' '.join(columns)})")
    return np.array(rows, dtype=np.float64).reshape(len(rows), len(use)), strs


def load_numeric(path: Path, text: str, columns: Sequence[str], *, delimiter: str | None = None,
                 skip_lines: int = 0, usecols: Sequence[int] | None = None) -> FloatArray:
    """A numeric table with exactly ``len(columns)`` columns per row, all finite.

    Fast path: :func:`numpy.loadtxt`; on any doubt the line-by-line :func:`scan_table` locates the
    bad line for the message.

    Returns:
        (R, C) float64 where C = ``len(usecols)`` or ``len(columns)``.
    """
    n = len(columns)
    data = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt(io.StringIO(text), dtype=np.float64, delimiter=delimiter, skiprows=skip_lines,
                              ndmin=2, usecols=usecols)
    except (ValueError, IndexError) as exc:
        logger.debug("%s: fast parse failed (%s); scanning line by line", path, exc)
        data = None
    ok = data is not None and len(data) > 0 and np.all(np.isfinite(data))
    if ok and usecols is None:
        ok = data.shape[1] == n
    elif ok and delimiter is not None:
        # usecols hides extra or missing trailing columns: count delimiters per data row
        counts = {ln.count(delimiter) for k, ln in enumerate(text.splitlines()) if k >= skip_lines and _is_data(ln)}
        ok = counts == {n - 1}
    if ok:
        return data
    values, _ = scan_table(path, text, columns, delimiter=delimiter, skip_lines=skip_lines, usecols=usecols)
    return values


def as_int(path: Path, values: FloatArray, *, field: str, text: str | None = None, skip_lines: int = 0) -> IntArray:
    """Float column -> int64, raising if any value is not integral (names the first bad line)."""
    r = np.rint(values)
    bad = np.flatnonzero(np.abs(values - r) > 1e-6)
    if bad.size:
        where = f"data row {bad[0] + 1}"
        if text is not None:
            where = f"line {data_line_numbers(text, skip_lines=skip_lines)[bad[0]]}"
        raise DataFormatError(f"{path}: {where}, field '{field}': expected an integer, found {values[bad[0]]!r}")
    return r.astype(np.int64)


def check_coordinates(path: Path, xy: FloatArray, *, fields: Sequence[str], lines: IntArray | None = None,
                      what: str = "data row") -> None:
    """Raise at the first row (file order) with a coordinate beyond :data:`MAX_ABS_COORD_M`.

    Args:
        xy: (N, 2) metres, rows in file order.
        fields: names of the source fields of x and y, quoted in the message.
        lines: (N,) source line numbers; without them the message names the row index.
    Raises:
        DataFormatError: naming file, line and field.
    """
    bad = ~(np.abs(np.asarray(xy, dtype=np.float64).reshape(-1, 2)) <= MAX_ABS_COORD_M)  # NaN counts as bad
    rows = np.flatnonzero(bad.any(axis=1))
    if rows.size == 0:
        return
    i = int(rows[0])
    j = int(np.argmax(bad[i]))
    where = f"line {lines[i]}" if lines is not None else f"{what} {i + 1}"
    raise DataFormatError(f"{path}: {where}, field '{fields[j]}': expected |coordinate| <= {MAX_ABS_COORD_M:g} m, "
                          f"found {xy[i, j]:.6g} m (an outlier or wrong units)")


def finish(path: Path, frame: IntArray, agent_id: IntArray, pos: FloatArray, vel: FloatArray | None,
           fps: float, source: str, *, lines: IntArray | None = None,
           fields: Sequence[str] = ("x", "y")) -> Trajectories:
    """Sort rows by (frame, agent_id), reject duplicates and outliers, fill velocities, build the table.

    Choice (row order): rows may come in any order, e.g. interleaved recordings or a person's row
    written after a later frame; they are sorted (stably), so each person's frames come out
    increasing and the table equals that of the sorted file. Two rows for one (frame, agent) are
    an error naming both lines: the formats have one sample per person and frame, and neither
    row is more right than the other.

    Args:
        frame, agent_id: (N,) int64 in file order.
        pos: (N, 2) float64 metres; vel: (N, 2) m/s or ``None`` for finite differences.
        fps: frames per second of ``frame``; ``t = frame / fps``.
        lines: (N,) source line numbers, for the messages.
        fields: the file's fields that give ``pos``'s x and y, for the messages.
    Raises:
        DataFormatError: no rows, a coordinate beyond :data:`MAX_ABS_COORD_M`, or two rows for the
            same (frame, agent).
    """
    from socialfg.data.kinematics import finite_difference_velocity

    if len(frame) == 0:
        raise DataFormatError(f"{path}: no data rows")
    check_coordinates(path, pos, fields=fields, lines=lines)
    order = np.lexsort((agent_id, frame))  # stable: equal keys keep their file order
    frame, agent_id, pos = frame[order], agent_id[order], pos[order]
    _reject_duplicates(path, frame, agent_id, order, lines)
    t = frame / float(fps)
    vel = finite_difference_velocity(frame, t, agent_id, pos) if vel is None else vel[order]
    return Trajectories(frame, t, agent_id, pos, vel, float(fps), source)


def _reject_duplicates(path: Path, frame: IntArray, agent_id: IntArray, order: IntArray,
                       lines: IntArray | None) -> None:
    """Raise at the first (frame, agent) of the sorted rows that has two rows, naming both lines
    (the later one first, as the line at fault)."""
    if len(frame) < 2:
        return
    dup = np.flatnonzero((frame[1:] == frame[:-1]) & (agent_id[1:] == agent_id[:-1]))
    if dup.size == 0:
        return
    k = int(dup[0])
    first, second = order[k], order[k + 1]  # file order: the sort is stable
    if lines is not None:
        where = f"line {lines[second]}: duplicate of line {lines[first]}"
    else:
        where = f"data row {second + 1}: duplicate of data row {first + 1}"
    raise DataFormatError(f"{path}: {where} (frame {frame[k]}, agent {agent_id[k]}; "
                          f"expected one row per frame and agent)")
