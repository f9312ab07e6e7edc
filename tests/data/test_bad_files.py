"""Every bad input raises a one-line DataFormatError naming the file (and line and field)."""
from pathlib import Path

import numpy as np
import pytest

from socialfg.data import (detect_format, load_csv, load_eth, load_hermes, load_map_xml, load_scene, load_sdd,
                           load_ucy)
from socialfg.errors import DataFormatError, InputError

RAW = Path(__file__).resolve().parents[2] / "data/raw"
ETH_ROW = "780 1 8.45 0 3.58 1.67 0 0.17\n"
HERMES_ROW = "1 29 136.802 786.632 159.41\n"
SDD_ROW = '0 674 493 718 577 0 0 0 0 "Pedestrian"\n'
H = "1 0 0\n0 1 0\n0 0 1\n"


def _raises(fn, path: Path, *needles: str) -> str:
    with pytest.raises(DataFormatError) as info:
        fn(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert path.name in msg
    for n in needles:
        assert n in msg, msg
    return msg


ETH_CASES = [
    ("empty", "", ("empty",)),
    ("blank", "\n  \n", ("empty",)),
    ("truncated", ETH_ROW + "786 1 9.1 0 3.6 1.6\n", ("line 2", "expected 8 columns", "found 6")),
    ("garbled", ETH_ROW + "786 1 9.1 0 abc 1.6 0 0.3\n", ("line 2", "'y'", "expected a number", "'abc'")),
    ("nan", ETH_ROW + "786 1 9.1 0 nan 1.6 0 0.3\n", ("line 2", "'y'", "finite")),
    ("inf", ETH_ROW + "786 1 inf 0 3.6 1.6 0 0.3\n", ("line 2", "'x'", "finite")),
    ("non-integer frame", ETH_ROW + "786.5 1 9.1 0 3.6 1.6 0 0.3\n", ("line 2", "'frame'", "integer")),
    ("duplicate", ETH_ROW + "786 1 9.1 0 3.6 1.6 0 0.3\n\n" + ETH_ROW, ("line 4", "duplicate")),
    ("wrong width everywhere", "1 2 3 4 5\n", ("line 1", "expected 8 columns")),
    ("one frame", ETH_ROW, ("frame rate",)),
]


@pytest.mark.parametrize("content, needles", [c[1:] for c in ETH_CASES], ids=[c[0] for c in ETH_CASES])
def test_eth_bad(tmp_path, content, needles):
    p = tmp_path / "obsmat.txt"
    p.write_text(content)
    _raises(load_eth, p, *needles)


def test_missing_file(tmp_path):
    for fn in (load_eth, load_hermes, load_ucy, load_sdd, load_csv, load_map_xml, load_scene, detect_format):
        _raises(fn, tmp_path / "nothere.txt", "not found")


def test_binary_file(tmp_path):
    p = tmp_path / "obsmat.txt"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    _raises(load_eth, p, "not a text file")


HERMES_CASES = [
    ("truncated", HERMES_ROW * 3 + "1 32 131.2\n", ("line 4", "expected 5 columns", "found 3")),
    ("garbled", HERMES_ROW + "1 30 13x.9 774.7 159.41\n", ("line 2", "'X'", "'13x.9'")),
    ("nan", HERMES_ROW + "1 30 NaN 774.7 159.41\n", ("line 2", "'X'", "finite")),
]


@pytest.mark.parametrize("content, needles", [c[1:] for c in HERMES_CASES], ids=[c[0] for c in HERMES_CASES])
def test_hermes_bad(tmp_path, content, needles):
    p = tmp_path / "uo-180-180-180.txt"
    p.write_text(content)
    _raises(load_hermes, p, *needles)


def test_hermes_big_file_bad_line_located(tmp_path):
    """A bad line deep in a real-size file is still located (fast path, then the scan)."""
    lines = (RAW / "HERMES/Corridor-1D/uo-180-180-180.txt").read_text().splitlines()
    lines[40000] = lines[40000].rsplit(" ", 1)[0]
    p = tmp_path / "uo-180-180-180.txt"
    p.write_text("\n".join(lines))
    _raises(load_hermes, p, "line 40001", "expected 5 columns")


def _vsp(points_per_spline: list[int], declared: list[int] | None = None, n_declared: int | None = None) -> str:
    declared = declared or points_per_spline
    out = [f"{n_declared if n_declared is not None else len(points_per_spline)} - the number of splines"]
    for n, d in zip(points_per_spline, declared):
        out.append(f"{d} - Num of control points")
        out += [f"{10.0 * k} -{5.0 * k} {30 * k} 90.0 - (2D point, m_id)" for k in range(n)]
    return "\r\n".join(out) + "\r\n"


def test_ucy_synthetic_ok(tmp_path):
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp([3, 4]))
    (tmp_path / "H.txt").write_text(H)
    tr = load_ucy(p)
    np.testing.assert_array_equal(tr.frame[tr.agent_id == 0], [10, 20, 30, 40, 50])
    np.testing.assert_allclose(tr.pos[tr.agent_id == 0][0], [10 / 3, -5 / 3])
    np.testing.assert_allclose(tr.vel[tr.agent_id == 0], [[10 / 1.2, -5 / 1.2]] * 5)


UCY_CASES = [
    ("points fewer than declared", dict(points_per_spline=[3, 2], declared=[3, 4]),
     ("spline 1 declares 4 control points, found 2", "truncated")),
    ("splines fewer than declared", dict(points_per_spline=[3], n_declared=2), ("declared 2 splines, found 1",)),
    ("points more than declared", dict(points_per_spline=[4, 3], declared=[3, 3]), ("line 6", "number of control points of spline 1")),
    ("more splines than declared", dict(points_per_spline=[3, 3], n_declared=1), ("declared 1 splines", "line 6")),
]


@pytest.mark.parametrize("kw, needles", [c[1:] for c in UCY_CASES], ids=[c[0] for c in UCY_CASES])
def test_ucy_counts_do_not_match(tmp_path, kw, needles):
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp(**kw))
    (tmp_path / "H.txt").write_text(H)
    _raises(load_ucy, p, *needles)


def test_ucy_garbled_and_header(tmp_path):
    (tmp_path / "H.txt").write_text(H)
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp([3]).replace("20.0 -10.0", "20.0 -1o.0"))
    _raises(load_ucy, p, "line 5", "'y'", "'-1o.0'")
    p.write_text("many - the number of splines\n")
    _raises(load_ucy, p, "line 1", "expected an integer")


def test_ucy_bad_or_missing_homography(tmp_path):
    p = tmp_path / "annotation.vsp"
    p.write_text(_vsp([3]))
    with pytest.raises(DataFormatError, match="H.txt.*not found"):
        load_ucy(p)
    (tmp_path / "H.txt").write_text("1 0 0\n0 1\n0 0 1\n")
    with pytest.raises(DataFormatError, match="H.txt: line 2"):
        load_ucy(p)


def _sdd_tree(tmp_path: Path, content: str, yaml: str = "hyang:\n   video7:\n      scale: 0.5\n") -> Path:
    d = tmp_path / "hyang" / "video7"
    d.mkdir(parents=True)
    (tmp_path / "estimated_scales.yaml").write_text(yaml)
    p = d / "annotations.txt"
    p.write_text(content)
    return p


def test_sdd_synthetic_ok(tmp_path):
    rows = ['0 0 0 2 2 0 0 0 0 "Pedestrian"', '0 2 0 4 2 6 0 0 1 "Pedestrian"', '0 2 0 4 2 12 1 0 0 "Pedestrian"',
            '1 0 0 2 2 0 0 0 0 "Biker"', '0 9 9 9 9 3 0 0 1 "Pedestrian"']
    tr = load_sdd(_sdd_tree(tmp_path, "\n".join(rows) + "\n"))
    np.testing.assert_array_equal(tr.frame, [0, 6])  # lost, biker and frame 3 dropped
    np.testing.assert_allclose(tr.pos, [[0.5, 0.5], [1.5, 0.5]])
    np.testing.assert_allclose(tr.vel, [[5.0, 0.0]] * 2)  # 1 m in 0.2 s


SDD_CASES = [
    ("truncated", SDD_ROW + "0 674 489 718 573 1 0 0\n", ("line 2", "expected 10 columns", "found 8")),
    ("garbled", SDD_ROW + '0 674 4?9 718 573 1 0 0 1 "Pedestrian"\n', ("line 2", "'ymin'")),
]


@pytest.mark.parametrize("content, needles", [c[1:] for c in SDD_CASES], ids=[c[0] for c in SDD_CASES])
def test_sdd_bad(tmp_path, content, needles):
    _raises(load_sdd, _sdd_tree(tmp_path, content), *needles)


def test_sdd_missing_scale(tmp_path):
    p = _sdd_tree(tmp_path, SDD_ROW, yaml="coupa:\n   video0:\n      scale: 0.02\n")
    with pytest.raises(DataFormatError, match="estimated_scales.yaml.*hyang: video7"):
        load_sdd(p)
    with pytest.raises(InputError):
        load_sdd(p, sampling_rate=0)


def test_csv_ok_and_fps(tmp_path, caplog):
    p = tmp_path / "t.csv"
    p.write_text("frame_id,agent_id,pos_x,pos_y,label,timestamp\n0,1,0,0,a,0.0\n10,1,1,0,a,0.4\n20,1,2,0,a,0.8\n")
    tr = load_csv(p)
    assert tr.fps == pytest.approx(25.0)
    np.testing.assert_allclose(tr.vel, [[2.5, 0]] * 3)
    p.write_text("frame_id,agent_id,pos_x,pos_y,vel_x,vel_y\n0,1,0,0,1,1\n1,1,1,0,1,1\n")
    tr = load_csv(p)
    assert tr.fps == 1.0 and "assuming" in caplog.text
    np.testing.assert_allclose(tr.vel, [[1, 1]] * 2)
    assert load_csv(p, fps=10.0).fps == 10.0


CSV_CASES = [
    ("missing column", "frame_id,agent_id,pos_x\n0,1,0\n", ("line 1", "missing pos_y")),
    ("truncated", "frame_id,agent_id,pos_x,pos_y,label\n0,1,0,0,a\n1,1,0\n", ("line 3", "expected 5 columns")),
    ("truncated unused column", "frame_id,agent_id,pos_x,pos_y,label\n0,1,0,0,a\n1,1,0,1\n",
     ("line 3", "expected 5 columns")),
    ("garbled", "frame_id,agent_id,pos_x,pos_y\n0,1,0,0\n1,1,x,0\n", ("line 3", "'pos_x'")),
    ("nan", "frame_id,agent_id,pos_x,pos_y\n0,1,0,0\n1,1,nan,0\n", ("line 3", "'pos_x'", "finite")),
    ("header only", "frame_id,agent_id,pos_x,pos_y\n", ("no data rows",)),
]


@pytest.mark.parametrize("content, needles", [c[1:] for c in CSV_CASES], ids=[c[0] for c in CSV_CASES])
def test_csv_bad(tmp_path, content, needles):
    p = tmp_path / "t.csv"
    p.write_text(content)
    _raises(load_csv, p, *needles)


def test_map_xml_bad(tmp_path):
    p = tmp_path / "map.xml"
    p.write_text('<Trial>\n<Lines>\n<Line x1="0" y1="0" x2="1" y2="0"/>\n<Line x1="0" y1="a" x2="1" y2="0"/>\n'
                 '</Lines></Trial>\n')
    _raises(load_map_xml, p, "line 4", "'y1'", "'a'")
    p.write_text('<Trial>\n<Line x1="0" y1="0" x2="1"/>\n</Trial>\n')
    _raises(load_map_xml, p, "line 2", "'y2'")
    p.write_text("<Trial>\n<Line x1='0'\n")
    _raises(load_map_xml, p, "invalid XML")


def test_unknown_format(tmp_path):
    p = tmp_path / "notes.txt"
    p.write_text("hello world\n")
    _raises(detect_format, p, "unknown format", "hello world")
    _raises(load_scene, p, "unknown format")
    (tmp_path / "empty.txt").write_text("")
    _raises(detect_format, tmp_path / "empty.txt", "empty")
    _raises(lambda q: load_scene(q, format="parquet"), p, "unknown format 'parquet'")
    d = tmp_path / "dir"
    d.mkdir()
    _raises(load_scene, d, "no known annotation file")
