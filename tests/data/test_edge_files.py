"""Edge-case inputs of every loader: no rows, duplicate rows, rows out of order, people seen once,
outlier coordinates, and a 1,000-person frame (files written in ``tmp_path``).

Choices tested here (docstrings of ``socialfg.data._table.finish`` and ``load_ucy``):
- a file without data rows is a one-line ``DataFormatError`` naming it;
- two rows for one (frame, person) are an error naming both lines (UCY cannot have them);
- rows (UCY: control points) out of order are sorted: the table equals that of the sorted file;
- a person seen once loads with velocity 0;
- a coordinate beyond ``MAX_ABS_COORD_M`` *in metres* (after cm -> m, pixels x scale, the
  homography) is an error naming file, line and field.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np
import pytest

from socialfg.data import load_csv, load_eth, load_hermes, load_map_xml, load_scene, load_sdd, load_ucy
from socialfg.data._table import MAX_ABS_COORD_M
from socialfg.errors import DataFormatError
from socialfg.types import Trajectories

RAW = Path(__file__).resolve().parents[2] / "data/raw"
H_ID = "1 0 0\n0 1 0\n0 0 1\n"
SDD_SCALE = 0.5  # m per pixel of the hand-made estimated_scales.yaml


def _raises(fn, path: Path, *needles: str) -> str:
    with pytest.raises(DataFormatError) as info:
        fn(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert path.name in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


def _same(a: Trajectories, b: Trajectories) -> None:
    for k in ("frame", "t", "agent_id", "pos", "vel"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.fps == b.fps


# --- one writer per row format: rows are (frame, person, x m, y m) -------------------------------

class Fmt(NamedTuple):
    name: str
    file: str  # relative to tmp_path
    header: str  # text before the first row (lines before the first data line)
    row: Callable[[int, int, float, float], str]
    load: Callable
    fields: tuple[str, str]  # the file fields that give x and y (quoted in messages)
    unit_m: float  # metres per file unit of those fields

    def write(self, tmp_path: Path, rows, *, text: str | None = None) -> Path:
        p = tmp_path / self.file
        p.parent.mkdir(parents=True, exist_ok=True)
        if self.name == "sdd":
            (tmp_path / "estimated_scales.yaml").write_text(f"hyang:\n   video7:\n      scale: {SDD_SCALE}\n")
        p.write_text(text if text is not None else self.header + "".join(self.row(*r) + "\n" for r in rows))
        return p

    def line(self, k: int) -> int:
        """Line number of the k-th (0-based) row written."""
        return self.header.count("\n") + k + 1


def _sdd_row(f: int, i: int, x: float, y: float, *, lost: int = 0, label: str = "Pedestrian") -> str:
    cx, cy = x / SDD_SCALE, y / SDD_SCALE  # a 2 px box centred on (x, y)
    return f'{i} {cx - 1:.6f} {cy - 1:.6f} {cx + 1:.6f} {cy + 1:.6f} {f} {lost} 0 0 "{label}"'


FMTS = [
    Fmt("eth", "obsmat.txt", "", lambda f, i, x, y: f"{f} {i} {x:.6f} 0 {y:.6f} 0 0 0", load_eth, ("x", "y"), 1.0),
    # HERMES: cm, and pos_x comes from Y, pos_y from X
    Fmt("hermes", "uo-180-180-180.txt", "", lambda f, i, x, y: f"{i} {f} {100 * y:.6f} {100 * x:.6f} 170.0",
        load_hermes, ("Y", "X"), 0.01),
    Fmt("sdd", "hyang/video7/annotations.txt", "", _sdd_row, load_sdd, ("xmin/xmax", "ymin/ymax"), SDD_SCALE),
    Fmt("csv", "t.csv", "frame_id,agent_id,pos_x,pos_y\n", lambda f, i, x, y: f"{f},{i},{x:.6f},{y:.6f}", load_csv,
        ("pos_x", "pos_y"), 1.0),
]
IDS = [f.name for f in FMTS]
# frames are multiples of 6, which SDD keeps (sampling_rate 6)
ROWS = [(0, 1, 1.0, 1.0), (6, 1, 1.5, 1.0), (6, 2, 3.0, 3.0), (12, 1, 2.0, 1.1), (12, 2, 3.2, 3.5)]


def _walk(n_people: int = 5, n_frames: int = 12, seed: int = 0) -> list[tuple[int, int, float, float]]:
    """A small seeded crowd, rows sorted by (frame, person), each person on its own frame range."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n_people):
        f0, f1 = rng.integers(0, 4), rng.integers(6, n_frames + 1)
        xy = rng.uniform(0, 10, 2) + np.cumsum(rng.normal(0, 0.3, (f1 - f0, 2)), axis=0)
        rows += [(6 * f, i + 1, float(p[0]), float(p[1])) for f, p in zip(range(f0, f1), xy)]
    return sorted(rows, key=lambda r: (r[0], r[1]))


# --- 1. no data rows ------------------------------------------------------------------------------

# (id, format, content, needle). test_bad_files.py has ETH "" / blank and the CSV header alone through
# their loaders; here every format, through its loader and load_scene. The header analogue of the
# header-less formats is a '#' comment line; a CSV's first line is its header (next test).
_CONTENTS = [("empty", "", "empty file"), ("blank", "  \n\t\n   \n", "empty file"),
             ("comment", "# frame id x y\n\n", "no data rows")]
NO_ROWS = [(f"{fmt.name}-{cid}", fmt, content, needle) for fmt in FMTS for cid, content, needle in _CONTENTS
           if not (fmt.name == "csv" and cid == "comment")] + [
    ("csv-header-blank", FMTS[3], "frame_id,agent_id,pos_x,pos_y\n\n   \n", "no data rows"),
    ("csv-header-comment", FMTS[3], "frame_id,agent_id,pos_x,pos_y\n# nothing yet\n", "no data rows"),
]


@pytest.mark.parametrize("fmt, content, needle", [c[1:] for c in NO_ROWS], ids=[c[0] for c in NO_ROWS])
def test_no_data_rows(tmp_path, fmt, content, needle):
    p = fmt.write(tmp_path, [], text=content)
    _raises(fmt.load, p, needle)
    _raises(load_scene, p, needle)  # HERMES / SDD: detected from the first data line, and there is none


def test_csv_header_only_through_load_scene(tmp_path):
    p = FMTS[3].write(tmp_path, [], text="frame_id,agent_id,pos_x,pos_y\n")
    _raises(load_scene, p, "no data rows")
    # a CSV's first line is its header, even a comment: the missing columns are named
    p = FMTS[3].write(tmp_path, [], text="# frame id x y\n\n")
    _raises(load_csv, p, "line 1", "expected header columns")


@pytest.mark.parametrize("content, needles", [
    ("", ("empty file",)),
    (" \r\n\r\n", ("empty file",)),
    ("0 - the number of splines\r\n", ("no data rows", "declares 0 splines")),  # the header alone
    ("3 - the number of splines\r\n", ("line 2", "declared 3 splines, found 0")),
], ids=["empty", "blank", "header-0", "header-3"])
def test_ucy_no_data_rows(tmp_path, content, needles):
    (tmp_path / "H.txt").write_text(H_ID)
    p = tmp_path / "annotation.vsp"
    p.write_text(content)
    _raises(load_ucy, p, *needles)
    _raises(load_scene, p, *needles)


def test_sdd_no_row_left_after_the_filters(tmp_path):
    """Rows exist but every one is lost, another label or off the 5 Hz grid: an error, not an
    empty scene that fails far from the file."""
    fmt = FMTS[2]
    text = "".join([_sdd_row(0, 1, 5, 5, lost=1) + "\n", _sdd_row(6, 2, 5, 5, label="Biker") + "\n",
                    _sdd_row(7, 3, 5, 5) + "\n"])  # frame 7: not kept at sampling_rate 6
    p = fmt.write(tmp_path, [], text=text)
    _raises(load_sdd, p, "no data rows left of 3", "lost = 0", "Pedestrian", "% 6")
    _raises(load_scene, p, "no data rows left")
    assert len(load_sdd(p, labels=None, sampling_rate=1)) == 2  # the same rows without the filters


# --- 2. duplicate (frame, person) rows ------------------------------------------------------------

@pytest.mark.parametrize("fmt", FMTS, ids=IDS)
def test_duplicate_rows_name_both_lines(tmp_path, fmt):
    rows = ROWS[:3] + [(6, 1, 1.6, 1.0)] + ROWS[3:]  # row 3 repeats (frame 6, person 1) of row 1
    msg = _raises(fmt.load, fmt.write(tmp_path, rows), f"line {fmt.line(3)}: duplicate of line {fmt.line(1)}",
                  "frame 6, agent 1")
    assert "expected one row per frame and agent" in msg
    # an exact copy of a row is no more acceptable: which of two recordings of a person is right is unknown
    rows = ROWS + [ROWS[0]]
    _raises(fmt.load, fmt.write(tmp_path, rows), f"line {fmt.line(len(ROWS))}: duplicate of line {fmt.line(0)}")


def test_sdd_duplicate_of_a_dropped_row_is_no_duplicate(tmp_path):
    """A lost row (dropped) and a kept row for the same (frame, track): only the kept one is read."""
    fmt = FMTS[2]
    lost = _sdd_row(6, 1, 9.0, 9.0, lost=1)
    p = fmt.write(tmp_path, [], text="".join(fmt.row(*r) + "\n" for r in ROWS) + lost + "\n")
    tr = load_sdd(p)
    assert len(tr) == len(ROWS)
    np.testing.assert_allclose(tr.pos[(tr.frame == 6) & (tr.agent_id == 1)], [[1.5, 1.0]])


def test_ucy_cannot_have_duplicates(tmp_path):
    """UCY ids are spline indices: two identical splines are two people, each sampled once per frame."""
    (tmp_path / "H.txt").write_text(H_ID)
    p = tmp_path / "annotation.vsp"
    spline = [(float(k), float(k), 25 * k) for k in range(3)]
    p.write_text(_vsp([spline, spline]))
    tr = load_ucy(p)
    np.testing.assert_array_equal(tr.agents, [0, 1])
    np.testing.assert_array_equal(tr.pos[tr.agent_id == 0], tr.pos[tr.agent_id == 1])


# --- 3. time going backwards: rows out of order are sorted -----------------------------------------

@pytest.mark.parametrize("fmt", FMTS, ids=IDS)
def test_rows_out_of_order_load_as_the_sorted_file(tmp_path, fmt):
    rows = _walk()
    ref = fmt.load(fmt.write(tmp_path / "sorted", rows))
    shuffled = [rows[k] for k in np.random.default_rng(1).permutation(len(rows))]
    by_person = sorted(rows, key=lambda r: (r[1], -r[0]))  # grouped by person, each person backwards in time
    for order in (shuffled, by_person, rows[::-1]):
        tr = fmt.load(fmt.write(tmp_path / "shuffled", order))
        _same(tr, ref)
        for a in tr.agents:  # each person's own frames come out increasing
            assert np.all(np.diff(tr.frame[tr.agent_id == a]) > 0)


@pytest.mark.parametrize("src, n", [("ETH/seq_eth/obsmat.txt", 600), ("HERMES/Corridor-1D/uo-050-180-180.txt", 3000)],
                         ids=["eth", "hermes"])
def test_real_file_shuffled_gives_the_same_scene(tmp_path, src, n):
    """A real file cut short and shuffled: same trajectories and (HERMES) the same estimated walls."""
    lines = (RAW / src).read_text().splitlines()[:n]
    a_dir, b_dir = tmp_path / "a", tmp_path / "b"
    a_dir.mkdir(), b_dir.mkdir()
    name = Path(src).name
    (a_dir / name).write_text("\n".join(lines) + "\n")
    (b_dir / name).write_text("\n".join(lines[k] for k in np.random.default_rng(0).permutation(n)) + "\n")
    fmt = src.split("/")[0].lower()
    a, b = load_scene(a_dir / name, format=fmt), load_scene(b_dir / name, format=fmt)
    _same(a.trajectories, b.trajectories)
    np.testing.assert_array_equal(a.obstacles.segments, b.obstacles.segments)


def _vsp(splines: list[list[tuple[float, float, float]]], extra: str = "") -> str:
    out = [f"{len(splines)} - the number of splines"]
    for pts in splines:
        out.append(f"{len(pts)} - Num of control points")
        out += [f"{x} {y} {f} 90.0 - (2D point, m_id)" for x, y, f in pts]
    return "\r\n".join(out) + "\r\n" + extra


def test_ucy_control_points_out_of_order_are_sorted(tmp_path):
    (tmp_path / "H.txt").write_text(H_ID)
    s0 = [(0.0, 0.0, 0), (10.0, 5.0, 25), (20.0, 5.0, 50), (30.0, 0.0, 80)]
    s1 = [(5.0, 5.0, 3), (5.0, 15.0, 40)]
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp([s0, s1]))
    ref = load_ucy(p)
    p.write_text(_vsp([[s0[2], s0[0], s0[3], s0[1]], s1[::-1]]))
    _same(load_ucy(p), ref)


# --- 4. a person seen in one frame only -------------------------------------------------------------

@pytest.mark.parametrize("fmt", FMTS, ids=IDS)
def test_person_seen_once_loads_with_finite_velocity(tmp_path, fmt):
    rows = ROWS + [(6, 9, 7.0, 7.0)]
    tr = fmt.load(fmt.write(tmp_path, rows))
    assert np.all(np.isfinite(tr.vel))
    np.testing.assert_array_equal(tr.vel[tr.agent_id == 9], [[0.0, 0.0]])  # ETH: the file's own, 0 here
    np.testing.assert_allclose(tr.pos[tr.agent_id == 9], [[7.0, 7.0]], atol=1e-5)


def test_everybody_seen_once(tmp_path):
    """No track has two rows: the CSV frame rate comes from the frame clock, velocities are 0."""
    p = tmp_path / "t.csv"
    p.write_text("frame_id,agent_id,pos_x,pos_y,timestamp\n" + "".join(f"{f},{f},{f},0,{f / 10}\n" for f in range(5)))
    tr = load_csv(p)
    assert tr.fps == pytest.approx(10.0)
    np.testing.assert_array_equal(tr.vel, np.zeros((5, 2)))


def test_ucy_spline_with_one_sample(tmp_path):
    (tmp_path / "H.txt").write_text(H_ID)
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp([[(0.0, 0.0, 0), (30.0, 0.0, 80)], [(5.0, 5.0, 5), (6.0, 5.0, 15)]]))
    tr = load_ucy(p)
    np.testing.assert_array_equal(tr.frame[tr.agent_id == 1], [10])
    np.testing.assert_array_equal(tr.vel[tr.agent_id == 1], [[0.0, 0.0]])
    assert np.all(np.isfinite(tr.vel))


def test_evaluate_survives_people_seen_once(tmp_path):
    """A HERMES run cut short plus one person seen in a single frame at every frame (training and
    test parts): learning and evaluating vanilla and ties (oracle detector) run, scores finite."""
    from socialfg.config import load_config
    from socialfg.evaluation.runner import evaluate

    rows = [ln for ln in (RAW / "HERMES/Corridor-1D/uo-180-180-180.txt").read_text().splitlines()
            if ln.strip() and int(ln.split()[1]) < 300]
    frames = sorted({int(ln.split()[1]) for ln in rows})
    # people at the corridor's middle (Y along it, X across it, cm), each for one frame only
    once = [f"{10000 + f} {f} {90.0 + 20 * (f % 3)} {200.0 + 5 * (f % 40)} 170.0" for f in frames]
    p = tmp_path / "uo-180-180-180.txt"
    p.write_text("\n".join(rows + once) + "\n")
    cfg = load_config(None, {"evaluation.max_frames": 2, "imputation.hypotheses": 2, "detection.detector": "oracle",
                             "imputation.calibrate": False})
    scene = load_scene(p, cfg=cfg.data)
    tr = scene.trajectories
    assert np.all(np.isfinite(tr.vel)) and np.all(tr.vel[tr.agent_id >= 10000] == 0)
    res = evaluate(scene, cfg=cfg, methods=("vanilla", "ties"), n_robots=1)
    assert res.rows
    for m in ("vanilla", "ties"):
        assert np.isfinite(res.summary["methods"][m]["mse"])
    assert all(r["robot"] < 10000 for r in res.rows)  # a one-frame person is never a robot
    for f in {r["frame"] for r in res.rows}:  # and one is in the crowd of every evaluated frame
        assert np.sum((tr.frame == f) & (tr.agent_id >= 10000)) == 1


# --- 5. outlier coordinates -------------------------------------------------------------------------

@pytest.mark.parametrize("value", [1e9, -1e12], ids=["1e9", "-1e12"])
@pytest.mark.parametrize("fmt", FMTS, ids=IDS)
def test_outlier_coordinate_names_file_line_field(tmp_path, fmt, value):
    rows = list(ROWS)
    rows[3] = (12, 1, 2.0, value)  # y of the 4th row
    msg = _raises(fmt.load, fmt.write(tmp_path, rows), f"line {fmt.line(3)}", f"field '{fmt.fields[1]}'",
                  f"<= {MAX_ABS_COORD_M:g} m")
    assert "outlier" in msg
    rows[1] = (6, 1, -value, 1.0)  # and an x earlier in the file: the first one is named
    _raises(fmt.load, fmt.write(tmp_path, rows), f"line {fmt.line(1)}", f"field '{fmt.fields[0]}'")


@pytest.mark.parametrize("fmt", [f for f in FMTS if f.unit_m != 1.0], ids=[f.name for f in FMTS if f.unit_m != 1.0])
def test_the_bound_applies_in_metres(tmp_path, fmt):
    """HERMES (cm) and SDD (pixels x scale): the raw number may exceed the bound, the metres may not."""
    near = 0.9 * MAX_ABS_COORD_M  # in metres; its raw value is beyond the bound (1 / 0.01, 1 / 0.5 x)
    rows = list(ROWS)
    rows[3] = (12, 1, near, 1.0)
    tr = fmt.load(fmt.write(tmp_path, rows))
    assert np.abs(tr.pos).max() == pytest.approx(near)
    rows[3] = (12, 1, 1.1 * MAX_ABS_COORD_M, 1.0)
    _raises(fmt.load, fmt.write(tmp_path, rows), f"line {fmt.line(3)}", f"field '{fmt.fields[0]}'")


def test_ucy_outlier_after_the_homography(tmp_path):
    (tmp_path / "H.txt").write_text("0.1 0 0\n0 0.1 0\n0 0 1\n")  # 10 px per metre
    p = tmp_path / "annotation.vsp"
    ok = [(0.0, 0.0, 0), (5e5, 0.0, 40)]  # 5e5 px = 5e4 m: in bound
    p.write_text(_vsp([ok]))
    assert np.abs(load_ucy(p).pos).max() < MAX_ABS_COORD_M
    p.write_text(_vsp([ok, [(0.0, 0.0, 0), (0.0, 3e6, 40), (0.0, 0.0, 80)]]))  # 3e6 px = 3e5 m, line 7
    _raises(load_ucy, p, "line 7", "field 'y'", "found 300000 m")
    _raises(load_scene, p, "line 7", "field 'y'")


def test_ucy_mistyped_frame(tmp_path):
    """A control point at frame 1e12 would make the 2.5 Hz sampling allocate 1e11 rows."""
    (tmp_path / "H.txt").write_text(H_ID)
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp([[(0.0, 0.0, 0), (1.0, 0.0, 40), (2.0, 0.0, 1e12), (3.0, 0.0, 80)]]))
    _raises(load_ucy, p, "line 5", "field 'frame'", "spans 1e+12 frames")


def test_outlier_obstacles(tmp_path):
    """Walls 1e9 m long would be sampled every quarter cell by the walkable map."""
    m = tmp_path / "map.xml"
    m.write_text('<Trial>\n<Line x1="0" y1="0" x2="1" y2="0"/>\n<Line x1="0" y1="0" x2="1e9" y2="0"/>\n</Trial>\n')
    _raises(load_map_xml, m, "line 3", "field 'x2'", "1e9")
    (tmp_path / "H.txt").write_text(H_ID)
    p = tmp_path / "annotation.vsp"
    spline = [(0.0, 0.0, 0), (10.0, 0.0, 40)]
    p.write_text(_vsp([spline], "1 - number of line obstacles\r\n0 0 1e9 0 0 - left(x,y) right(x,y), type\r\n"))
    _raises(load_ucy, p, "line 6", "field 'x2'")  # lines 1-4 the spline, 5 the count
    p.write_text(_vsp([spline], "1 - number of cylinder obstacles\r\n5 5 (center)\r\n2e9 2 0 (radius, type, id)\r\n"
                                "0 0 (start and end time)\r\n"))
    _raises(load_ucy, p, "line 6", "field 'radius'")  # named by its centre line


# --- 6. 1,000 people in one frame -------------------------------------------------------------------

def write_crowd_csv(path: Path, *, n: int = 1000, n_frames: int = 40, hz: float = 10.0, side_m: float = 60.0,
                    seed: int = 0) -> Path:
    """``n`` people over ``n_frames`` at ``hz`` in a ``side_m`` square: a jittered grid of lanes
    walking +x and -x at 1.3 m/s (alternate rows), so nobody overlaps; columns with a timestamp."""
    rng = np.random.default_rng(seed)
    k = int(np.ceil(np.sqrt(n)))
    iy, ix = np.divmod(np.arange(n), k)
    walk = 1.3 * (n_frames - 1) / hz  # metres walked; the grid leaves room for it in x
    x0 = walk / 2 + (ix + 0.5) * (side_m - walk) / k + rng.uniform(-0.2, 0.2, n)
    y0 = (iy + 0.5) * side_m / k + rng.uniform(-0.2, 0.2, n)
    vx = np.where(iy % 2 == 0, 1.3, -1.3) + rng.normal(0, 0.1, n)
    vy = rng.normal(0, 0.05, n)
    lines = ["frame_id,agent_id,pos_x,pos_y,timestamp"]
    for f in range(n_frames):
        t = f / hz - (n_frames - 1) / (2 * hz)  # centred: positions stay around the start grid
        x, y = x0 + vx * t, y0 + vy * t
        lines += [f"{f},{i},{x[i]:.3f},{y[i]:.3f},{f / hz:.2f}" for i in range(n)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.slow
def test_thousand_people_load_and_impute(tmp_path):
    """1,000 people in every frame, 40 frames at 10 Hz in 60 m x 60 m, default config (learned
    detector, model learned from the training split): one robot frame is imputed. Measured on one
    core: 6.5-9 s, peak RSS 0.51 GB (0.49 GB with 50 people: the learned detector dominates; 0.30 GB
    with the oracle detector)."""
    from socialfg.api_scenes import impute_at
    from socialfg.config import load_config

    p = write_crowd_csv(tmp_path / "crowd1000.csv")
    cfg = load_config(None)
    scene = load_scene(p, cfg=cfg.data)
    tr = scene.trajectories
    assert len(tr) == 40_000 and len(tr.agents) == 1000 and tr.fps == pytest.approx(10.0)
    assert np.ptp(tr.pos, axis=0).max() <= 60.0 and np.all(np.isfinite(tr.vel))
    robot = int(tr.agent_id[np.argmin(np.linalg.norm(tr.pos - 30.0, axis=1))])
    info, written = impute_at(scene, robot, frame=None, model=None, cfg=cfg, out=tmp_path / "out")
    assert all(Path(w).exists() for w in written)
    z = np.load(tmp_path / "out" / "hypotheses.npz")
    for key in z.files:
        assert np.all(np.isfinite(z[key])), key
    assert np.all((z["q"] >= 0) & (z["q"] <= 1))
    assert info["n_detected"] > 0 and info["n_hidden"] > 0
