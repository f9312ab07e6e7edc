"""UCY "Crowds by Example" loader (``annotation.vsp`` splines in pixels, mapped with ``H.txt``)."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from socialfg.data._table import finish, parse_float, read_text
from socialfg.errors import DataFormatError
from socialfg.types import FloatArray, Trajectories

logger = logging.getLogger(__name__)

UCY_FPS = 25.0  # video frame rate of the control-point frame numbers
SAMPLE_STEP = 10  # OpenTraj samples every 10th video frame -> 2.5 Hz
_POINT_FIELDS = ("x", "y", "frame", "gaze_deg")


def load_homography(path: str | Path) -> FloatArray:
    """A 3x3 homography from a whitespace text file.

    Returns:
        (3, 3) float64.
    Raises:
        DataFormatError: missing file, not 3 rows of 3 finite numbers.
    """
    p = Path(path)
    text = read_text(p, layout="a 3x3 homography (3 rows of 3 numbers)")
    rows = [ln.split() for ln in text.splitlines() if ln.strip()]
    if len(rows) != 3:
        raise DataFormatError(f"{p}: expected 3 rows of a 3x3 homography, found {len(rows)}")
    h = np.zeros((3, 3))
    for i, r in enumerate(rows):
        if len(r) != 3:
            raise DataFormatError(f"{p}: line {i + 1}: expected 3 numbers of a 3x3 homography, found {len(r)}")
        for j, tok in enumerate(r):
            h[i, j] = parse_float(p, tok, line=i + 1, field=f"H[{i},{j}]")
    return h


def apply_homography(h: FloatArray, xy: FloatArray) -> FloatArray:
    """Map (P, 2) points with ``h`` in homogeneous coordinates (divide by w)."""
    q = np.c_[xy, np.ones(len(xy))] @ h.T
    return q[:, :2] / q[:, 2:3]


def _head(text: str) -> str:
    """A vsp line without its ' - comment' tail."""
    return text.split(" - ", 1)[0]


def _count(path: Path, line: str | None, line_no: int, what: str) -> int:
    """The integer of a 'N - comment' header line."""
    if line is None:
        raise DataFormatError(f"{path}: line {line_no}: expected '{what}', found end of file (truncated)")
    tok = _head(line).split()
    if len(tok) != 1:
        raise DataFormatError(f"{path}: line {line_no}: expected one integer ({what}), found {line.strip()!r}")
    try:
        n = int(tok[0])
    except ValueError as exc:
        raise DataFormatError(f"{path}: line {line_no}, field '{what}': expected an integer, found {tok[0]!r}") from exc
    if n < 0:
        raise DataFormatError(f"{path}: line {line_no}, field '{what}': expected >= 0, found {n}")
    return n


def read_vsp(path: str | Path) -> list[tuple[FloatArray, int]]:
    """Parse the splines of a vsp file.

    Returns:
        One ``(points (K, 4) [x px, y px, frame, gaze deg], first line number)`` per spline.
    Raises:
        DataFormatError: declared counts that do not match the content, short or garbled rows.
    """
    p = Path(path)
    text = read_text(p, layout="UCY annotation.vsp ('N - the number of splines', then splines)")
    raw = text.splitlines()
    # keep original line numbers while skipping blank lines
    idx = [i for i, ln in enumerate(raw) if ln.strip()]
    lines = [raw[i] for i in idx]

    def no(k: int) -> int:
        return idx[k] + 1 if k < len(idx) else len(raw) + 1

    def count(k: int, what: str) -> int:
        return _count(p, lines[k] if k < len(lines) else None, no(k), what)

    n_splines = count(0, "number of splines")
    k = 1
    splines = []
    for s in range(n_splines):
        if k >= len(lines):
            raise DataFormatError(f"{p}: line {no(k)}: declared {n_splines} splines, found {s} (truncated file)")
        n_pts = count(k, f"number of control points of spline {s}")
        start = k
        k += 1
        pts = np.zeros((n_pts, 4))
        for j in range(n_pts):
            if k >= len(lines):
                raise DataFormatError(f"{p}: line {no(k)}: spline {s} declares {n_pts} control points, "
                                      f"found {j} (truncated file)")
            tok = _head(lines[k]).split()
            if len(tok) != 4:
                raise DataFormatError(f"{p}: line {no(k)}: expected 4 fields (x y frame gaze) of control point "
                                      f"{j + 1}/{n_pts} of spline {s}, found {len(tok)} "
                                      f"(declared count does not match, or a truncated row)")
            pts[j] = [parse_float(p, t, line=no(k), field=f) for t, f in zip(tok, _POINT_FIELDS)]
            k += 1
        splines.append((pts, no(start)))
    if k < len(lines):
        raise DataFormatError(f"{p}: line {no(k)}: declared {n_splines} splines but more data follows "
                              f"({lines[k].strip()[:40]!r})")
    return splines


def load_ucy(path: str | Path, *, homography: str | Path | None = None) -> Trajectories:
    """Read a UCY ``annotation.vsp`` into metres, sampled every 10 video frames (2.5 Hz).

    As OpenTraj's ``load_crowds``: drop the " - comment" tails, map each control point (pixels,
    origin at the image centre) with H (homogeneous, divide by w), then interpolate each spline
    linearly at the frames that are multiples of 10 from ``floor(first / 10) * 10 + 10`` up to,
    excluding, its last control point. Agent id = spline index (0-based, file order); fps = 25.

    Choice: velocities are central finite differences (one-sided at the ends) instead of
    OpenTraj's NaN first sample; a spline too short to get a sample is dropped (logged).

    Args:
        path: the ``annotation.vsp`` file.
        homography: pixel -> metre 3x3 matrix file; default ``H.txt`` beside ``path``.
    Returns:
        Trajectories in metres.
    Raises:
        DataFormatError: missing/garbled vsp or H, counts that do not match, frames that decrease.
    """
    p = Path(path)
    splines = read_vsp(p)
    h = load_homography(homography if homography is not None else p.with_name("H.txt"))
    frames, agents, poss = [], [], []
    dropped = 0
    for s, (pts, line) in enumerate(splines):
        if len(pts) == 0:
            dropped += 1
            continue
        f = pts[:, 2]
        if np.any(np.diff(f) < 0):
            raise DataFormatError(f"{p}: line {line}: spline {s}: expected non-decreasing control-point frames, "
                                  f"found {f[np.flatnonzero(np.diff(f) < 0)[0]:][:2].tolist()}")
        xy = apply_homography(h, pts[:, :2])
        if not np.all(np.isfinite(xy)):
            raise DataFormatError(f"{p}: line {line}: spline {s}: homography maps a point to infinity")
        start = np.floor(f[0] / SAMPLE_STEP) * SAMPLE_STEP + SAMPLE_STEP
        fk = np.arange(start, f[-1], SAMPLE_STEP)
        if fk.size == 0:
            dropped += 1
            continue
        frames.append(fk.astype(np.int64))
        agents.append(np.full(len(fk), s, dtype=np.int64))
        poss.append(np.stack([np.interp(fk, f, xy[:, 0]), np.interp(fk, f, xy[:, 1])], axis=1))
    if not frames:
        raise DataFormatError(f"{p}: no spline long enough to sample (expected control points spanning > 10 frames)")
    if dropped:
        logger.info("%s: %d splines too short to sample were dropped", p, dropped)
    return finish(p, np.concatenate(frames), np.concatenate(agents), np.concatenate(poss), None, UCY_FPS,
                  f"ucy:{p}")
