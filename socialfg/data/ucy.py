"""UCY "Crowds by Example" loader (``annotation.vsp`` splines in pixels, mapped with ``H.txt``)."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from socialfg.data._table import check_coordinates, finish, parse_float, read_text
from socialfg.errors import DataFormatError
from socialfg.types import FloatArray, Obstacles, Trajectories

logger = logging.getLogger(__name__)

UCY_FPS = 25.0  # video frame rate of the control-point frame numbers
SAMPLE_STEP = 10  # OpenTraj samples every 10th video frame -> 2.5 Hz
# Longest time one spline may span: a day of video. The recordings last minutes (zara02: 7 min);
# a mistyped frame (1e12) would otherwise make the sampling allocate one row per 10 frames.
MAX_SPLINE_SPAN_FRAMES = int(24 * 3600 * UCY_FPS)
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


@dataclass(frozen=True)
class VspObstacles:
    """The optional obstacle sections after the splines of a vsp file (the students and university
    recordings have them; the Zara ones do not), in pixels as the file holds them.

    Attributes:
        lines: (K, 2, 2) float64 line obstacles, ``[[x1, y1], [x2, y2]]`` pixels; line_type: (K,) int64.
        cylinders: (M, 3) float64 ``cx, cy, r`` pixels; cylinder_type, cylinder_id: (M,) int64;
            cylinder_frames: (M, 2) int64 start and end video frame (``0 0``: the whole recording).
        line_rows, cylinder_rows: (K,), (M,) int64 source line of each line obstacle and of each
            cylinder's centre, for the messages (empty for hand-built objects).
    """

    lines: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    line_type: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cylinders: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    cylinder_type: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cylinder_id: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cylinder_frames: NDArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    line_rows: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cylinder_rows: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def _fields(p: Path, line: str | None, line_no: int, n: int, what: str) -> list[str]:
    """The ``n`` fields of a data line (before its ' - comment' or ' (comment)' tail)."""
    if line is None:
        raise DataFormatError(f"{p}: line {line_no}: expected {what}, found end of file (truncated)")
    tok = _head(line).split("(", 1)[0].split()
    if len(tok) != n:
        raise DataFormatError(f"{p}: line {line_no}: expected {n} fields ({what}), found {len(tok)}")
    return tok


def _parse_vsp(path: str | Path) -> tuple[list[tuple[FloatArray, int, NDArray]], VspObstacles]:
    """Splines and obstacle sections of a vsp file (see :func:`read_vsp`, :func:`read_vsp_obstacles`).

    Layout after the splines, each section optional, in this order: ``K - number of line
    obstacles`` then K lines ``x1 y1 x2 y2 type``; ``M - number of cylinder obstacles`` then per
    cylinder three lines ``cx cy (center)``, ``r type id (radius, type, id)``, ``t0 t1 (start and
    end time)``.
    """
    p = Path(path)
    text = read_text(p, layout="UCY annotation.vsp ('N - the number of splines', then splines)")
    # splines: (points, line of the spline's header, line of each point)
    raw = text.splitlines()
    # keep original line numbers while skipping blank lines
    idx = [i for i, ln in enumerate(raw) if ln.strip()]
    lines = [raw[i] for i in idx]

    def no(k: int) -> int:
        return idx[k] + 1 if k < len(idx) else len(raw) + 1

    def count(k: int, what: str) -> int:
        return _count(p, lines[k] if k < len(lines) else None, no(k), what)

    def line_at(k: int) -> str | None:
        return lines[k] if k < len(lines) else None

    def num(tok: str, k: int, what: str) -> float:
        return parse_float(p, tok, line=no(k), field=what)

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
        pt_lines = np.zeros(n_pts, dtype=np.int64)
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
            pt_lines[j] = no(k)
            k += 1
        splines.append((pts, no(start), pt_lines))
    seg, seg_type, cyl, cyl_type, cyl_id, cyl_frames, seg_rows, cyl_rows = [], [], [], [], [], [], [], []
    if k < len(lines) and "line obstacles" in lines[k]:
        n_lines = count(k, "number of line obstacles")
        k += 1
        for j in range(n_lines):
            tok = _fields(p, line_at(k), no(k), 5, f"x1 y1 x2 y2 type of line obstacle {j + 1}/{n_lines}")
            x1, y1, x2, y2 = (num(t, k, f) for t, f in zip(tok[:4], ("x1", "y1", "x2", "y2")))
            seg.append([[x1, y1], [x2, y2]])
            seg_type.append(int(num(tok[4], k, "type")))
            seg_rows.append(no(k))
            k += 1
    if k < len(lines) and "cylinder obstacles" in lines[k]:
        n_cyl = count(k, "number of cylinder obstacles")
        k += 1
        for j in range(n_cyl):
            what = f"of cylinder obstacle {j + 1}/{n_cyl}"
            cyl_rows.append(no(k))
            cx, cy = (num(t, k, f) for t, f in zip(_fields(p, line_at(k), no(k), 2, f"cx cy {what}"), ("cx", "cy")))
            k += 1
            r, ty, ci = (num(t, k, f) for t, f in zip(_fields(p, line_at(k), no(k), 3, f"radius type id {what}"),
                                                      ("radius", "type", "id")))
            k += 1
            t0, t1 = (num(t, k, f) for t, f in zip(_fields(p, line_at(k), no(k), 2, f"start end time {what}"),
                                                   ("start", "end")))
            k += 1
            if r < 0:
                raise DataFormatError(f"{p}: line {no(k - 2)}: field 'radius': expected >= 0, found {r}")
            cyl.append([cx, cy, r])
            cyl_type.append(int(ty))
            cyl_id.append(int(ci))
            cyl_frames.append([int(t0), int(t1)])
    if k < len(lines):
        raise DataFormatError(f"{p}: line {no(k)}: declared {n_splines} splines (and the obstacle sections) but "
                              f"more data follows ({lines[k].strip()[:40]!r})")
    obs = VspObstacles(np.asarray(seg, dtype=np.float64).reshape(-1, 2, 2), np.asarray(seg_type, dtype=np.int64),
                       np.asarray(cyl, dtype=np.float64).reshape(-1, 3), np.asarray(cyl_type, dtype=np.int64),
                       np.asarray(cyl_id, dtype=np.int64), np.asarray(cyl_frames, dtype=np.int64).reshape(-1, 2),
                       np.asarray(seg_rows, dtype=np.int64), np.asarray(cyl_rows, dtype=np.int64))
    return splines, obs


def read_vsp(path: str | Path) -> list[tuple[FloatArray, int]]:
    """Parse the splines of a vsp file.

    Returns:
        One ``(points (K, 4) [x px, y px, frame, gaze deg], first line number)`` per spline.
    Raises:
        DataFormatError: declared counts that do not match the content, short or garbled rows.
    """
    return [(pts, line) for pts, line, _ in _parse_vsp(path)[0]]


def read_vsp_obstacles(path: str | Path) -> VspObstacles:
    """The line and cylinder obstacle sections of a vsp file, pixels (empty when it has none)."""
    return _parse_vsp(path)[1]


CYLINDER_SIDES = 12  # a cylinder obstacle becomes a regular polygon of this many wall segments


def vsp_obstacles_m(obs: VspObstacles, h: FloatArray, *, path: str | Path = "vsp obstacles") -> Obstacles:
    """The vsp obstacles as wall segments in metres (``h``: pixel -> metre homography).

    Choice: line obstacles become segments (zero-length ones are dropped); only the cylinders
    present for the whole recording (start = end = 0) become obstacles, as regular
    ``CYLINDER_SIDES``-gons (the radius mapped as the distance of the mapped centre to the
    mapped centre + (r, 0)); cylinders with a frame window (objects that come and go, e.g. a
    parked bicycle) are left out because :class:`Obstacles` is static. The ``type`` fields are
    kept in :class:`VspObstacles` but not interpreted (the format does not document them).

    Raises:
        DataFormatError: an obstacle mapped to infinity or beyond
            :data:`~socialfg.data._table.MAX_ABS_COORD_M` (named by its line when ``obs`` has them).
    """
    segs = []
    if len(obs.lines):
        a = apply_homography(h, obs.lines[:, 0])
        b = apply_homography(h, obs.lines[:, 1])
        _check_obstacle(path, a, ("x1", "y1"), obs.line_rows, "line obstacle")
        _check_obstacle(path, b, ("x2", "y2"), obs.line_rows, "line obstacle")
        keep = np.linalg.norm(b - a, axis=1) > 1e-9
        segs.append(np.stack([a[keep], b[keep]], axis=1))
    static = (obs.cylinder_frames[:, 0] == 0) & (obs.cylinder_frames[:, 1] == 0)
    if static.any():
        c = obs.cylinders[static]
        centre = apply_homography(h, c[:, :2])
        edge = apply_homography(h, c[:, :2] + np.c_[c[:, 2], np.zeros(len(c))])
        r = np.linalg.norm(edge - centre, axis=1)
        rows = obs.cylinder_rows[static] if len(obs.cylinder_rows) == len(static) else np.zeros(0, dtype=np.int64)
        _check_obstacle(path, centre, ("cx", "cy"), rows, "cylinder obstacle")
        _check_obstacle(path, np.c_[r, np.zeros(len(r))], ("radius", "radius"), rows, "cylinder obstacle")
        ang = np.linspace(0.0, 2.0 * np.pi, CYLINDER_SIDES + 1)
        ring = centre[:, None, :] + r[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)[None]
        segs.append(np.stack([ring[:, :-1], ring[:, 1:]], axis=2).reshape(-1, 2, 2))
    if not segs:
        return Obstacles()
    return Obstacles(np.concatenate(segs))


def _check_obstacle(path: str | Path, xy: FloatArray, fields: tuple[str, str], rows: NDArray, what: str) -> None:
    """Mapped obstacle points: finite and within the coordinate bound (a wall 1e9 m long would be
    sampled cell by cell when the walkable map is built)."""
    lines = rows if len(rows) == len(xy) else None
    bad = np.flatnonzero(~np.all(np.isfinite(xy), axis=1))
    if bad.size:
        where = f"line {lines[bad[0]]}" if lines is not None else f"{what} {bad[0] + 1}"
        raise DataFormatError(f"{path}: {where}: the homography maps this {what} to infinity")
    check_coordinates(Path(path), xy, fields=fields, lines=lines, what=what)


def load_ucy(path: str | Path, *, homography: str | Path | None = None) -> Trajectories:
    """Read a UCY ``annotation.vsp`` into metres, sampled every 10 video frames (2.5 Hz).

    As OpenTraj's ``load_crowds``: drop the " - comment" tails, map each control point (pixels,
    origin at the image centre) with H (homogeneous, divide by w), then interpolate each spline
    linearly at the frames that are multiples of 10 from ``floor(first / 10) * 10 + 10`` up to,
    excluding, its last control point. Agent id = spline index (0-based, file order); fps = 25.

    Choice: velocities are central finite differences (one-sided at the ends) instead of
    OpenTraj's NaN first sample; a spline too short to get a sample is dropped (logged); a
    spline with a single sample gets velocity 0. Control points out of frame order are sorted
    by frame (stably; logged) rather than rejected: each is a timed position, so the sorted
    spline is the only reading of it, as rows out of order in the other formats. Duplicate
    (frame, agent) rows cannot occur: the id is the spline index and its samples are distinct.
    Control points mapped beyond :data:`~socialfg.data._table.MAX_ABS_COORD_M` are rejected
    (in metres, after the homography), as are obstacles.

    Args:
        path: the ``annotation.vsp`` file.
        homography: pixel -> metre 3x3 matrix file; default ``H.txt`` beside ``path``.
    Returns:
        Trajectories in metres.
    Raises:
        DataFormatError: missing/garbled vsp or H, counts that do not match, no spline, an
            outlier control point or obstacle (its line and field).
    """
    return load_ucy_scene(path, homography=homography)[0]


def load_ucy_scene(path: str | Path, *, homography: str | Path | None = None) -> tuple[Trajectories, Obstacles]:
    """:func:`load_ucy` and the vsp's own obstacles (:func:`vsp_obstacles_m`) from one parse of
    the file and one read of the homography."""
    p = Path(path)
    splines, obstacles = _parse_vsp(p)
    h = load_homography(homography if homography is not None else p.with_name("H.txt"))
    return _sampled_trajectories(p, splines, h), vsp_obstacles_m(obstacles, h, path=p)


def _sampled_trajectories(p: Path, splines: list[tuple[FloatArray, int, NDArray]], h: FloatArray) -> Trajectories:
    """The splines mapped with ``h`` and sampled as :func:`load_ucy` describes."""
    if not splines:
        raise DataFormatError(f"{p}: no data rows (the file declares 0 splines)")
    frames, agents, poss = [], [], []
    dropped = reordered = 0
    for s, (pts, _, pt_lines) in enumerate(splines):
        if len(pts) == 0:
            dropped += 1
            continue
        if np.any(np.diff(pts[:, 2]) < 0):  # control points out of frame order: sort (load_ucy)
            o = np.argsort(pts[:, 2], kind="stable")
            pts, pt_lines = pts[o], pt_lines[o]
            reordered += 1
        f = pts[:, 2]
        if f[-1] - f[0] > MAX_SPLINE_SPAN_FRAMES:
            far = pt_lines[-1] if f[-1] - np.median(f) >= np.median(f) - f[0] else pt_lines[0]  # the odd one out
            raise DataFormatError(f"{p}: line {far}, field 'frame': spline {s} spans {f[-1] - f[0]:.6g} frames, "
                                  f"expected <= {MAX_SPLINE_SPAN_FRAMES} (a day at {UCY_FPS:g} fps)")
        xy = apply_homography(h, pts[:, :2])
        bad = np.flatnonzero(~np.all(np.isfinite(xy), axis=1))
        if bad.size:
            raise DataFormatError(f"{p}: line {pt_lines[bad[0]]}: spline {s}: homography maps the point to infinity")
        check_coordinates(p, xy, fields=("x", "y"), lines=pt_lines)  # in metres, after the homography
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
    if reordered:
        logger.info("%s: control points of %d splines were out of frame order and were sorted", p, reordered)
    return finish(p, np.concatenate(frames), np.concatenate(agents), np.concatenate(poss), None, UCY_FPS,
                  f"ucy:{p}")
