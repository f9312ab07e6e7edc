"""Obstacles of a scene: UCY vsp files with the optional obstacle sections (students / university
recordings; the layout of OpenTraj's students03 annotation.vsp, on a hand-made file with every
section), and HERMES walls measured on the training part only."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from socialfg.data import load_scene
from socialfg.data.ucy import CYLINDER_SIDES, read_vsp, read_vsp_obstacles, vsp_obstacles_m
from socialfg.errors import DataFormatError

SPLINES = """2 - the number of splines
3 - Num of control points
0.000000 0.000000 0 90.0 - (2D point, m_id)
10.000000 0.000000 25 90.0 - (2D point, m_id)
20.000000 0.000000 50 90.0 - (2D point, m_id)
2 - Num of control points
0.000000 5.000000 0 90.0 - (2D point, m_id)
0.000000 25.000000 60 90.0 - (2D point, m_id)
"""
OBSTACLES = """3 - number of line obstacles
-10.000000 -10.000000 30.000000 -10.000000 1 - left(x,y) right(x,y), type
5.000000 5.000000 5.000000 5.000000 0 - left(x,y) right(x,y), type
-10.000000 40.000000 30.000000 40.000000 0 - left(x,y) right(x,y), type
2 - number of cylinder obstacles
15.000000 20.000000 (center)
2.000000 2 0 (radius, type, id)
0 0 (start and end time)
-5.000000 20.000000 (center)
1.000000 2 1 (radius, type, id)
10 40 (start and end time)
"""
H_SCALE = "0.1 0 0\n0 0.1 0\n0 0 1\n"  # 10 px per metre


def _write(tmp_path: Path, text: str) -> Path:
    d = tmp_path / "students99"
    d.mkdir()
    (d / "H.txt").write_text(H_SCALE)
    (d / "annotation.vsp").write_text(text)
    return d / "annotation.vsp"


def test_every_section_parses(tmp_path):
    p = _write(tmp_path, SPLINES + OBSTACLES)
    assert len(read_vsp(p)) == 2
    obs = read_vsp_obstacles(p)
    np.testing.assert_array_equal(obs.lines[0], [[-10, -10], [30, -10]])
    np.testing.assert_array_equal(obs.line_type, [1, 0, 0])
    np.testing.assert_array_equal(obs.cylinders, [[15, 20, 2], [-5, 20, 1]])
    np.testing.assert_array_equal(obs.cylinder_id, [0, 1])
    np.testing.assert_array_equal(obs.cylinder_frames, [[0, 0], [10, 40]])


def test_obstacles_in_metres(tmp_path):
    obs = read_vsp_obstacles(_write(tmp_path, SPLINES + OBSTACLES))
    seg = vsp_obstacles_m(obs, np.diag([0.1, 0.1, 1.0])).segments
    # two lines (the zero-length one dropped) + the whole-recording cylinder as a polygon
    assert len(seg) == 2 + CYLINDER_SIDES
    np.testing.assert_allclose(seg[0], [[-1, -1], [3, -1]])
    ring = seg[2:].reshape(-1, 2)
    np.testing.assert_allclose(np.linalg.norm(ring - [1.5, 2.0], axis=1), 0.2, atol=1e-12)


def test_load_scene_adds_the_vsp_obstacles(tmp_path):
    scene = load_scene(_write(tmp_path, SPLINES + OBSTACLES))
    assert len(scene.obstacles.segments) == 2 + CYLINDER_SIDES
    assert len(scene.trajectories.agents) == 2


def test_zara_has_no_obstacle_section_and_is_unchanged():
    vsp = Path(__file__).resolve().parents[2] / "data/raw/UCY/zara01/annotation.vsp"
    obs = read_vsp_obstacles(vsp)
    assert len(obs.lines) == 0 and len(obs.cylinders) == 0
    assert len(read_vsp(vsp)) == 148


@pytest.mark.parametrize("cut,needle", [
    (OBSTACLES.split("\n-10.000000 40")[0] + "\n", "line obstacle 3/3"),       # a line obstacle missing
    (OBSTACLES.replace("2.000000 2 0 (radius", "2.000000 2 (radius"), "radius type id"),  # a short row
    (OBSTACLES.rsplit("\n10 40", 1)[0] + "\n", "start end time"),              # truncated cylinder
    (OBSTACLES + "junk\n", "more data follows"),
])
def test_bad_obstacle_sections_name_the_line(tmp_path, cut, needle):
    p = _write(tmp_path, SPLINES + cut)
    with pytest.raises(DataFormatError, match=needle) as err:
        read_vsp_obstacles(p)
    assert "annotation.vsp: line" in str(err.value)


def test_hermes_walls_come_from_the_training_part_only(tmp_path):
    """Scrambling the test part of a HERMES file (the last 30 % of frames) leaves the walls as they are."""
    src = Path(__file__).resolve().parents[2] / "data/raw/HERMES/Corridor-1D/uo-050-180-180.txt"
    rows = [ln.split() for ln in src.read_text().splitlines() if ln.strip()]
    frames = sorted({int(float(r[1])) for r in rows})
    cut = frames[int(0.7 * (len(frames) - 1))]
    rng = np.random.default_rng(0)
    out = []
    for r in rows:
        if int(float(r[1])) > cut:  # move the test part's people far along the corridor
            r = r[:2] + [f"{float(r[2]) + rng.uniform(-300, 300):.2f}"] + r[3:]
        out.append(" ".join(r))
    d = tmp_path / "Corridor-1D"
    d.mkdir()
    (d / src.name).write_text("\n".join(out) + "\n")
    a, b = load_scene(src), load_scene(d / src.name)
    np.testing.assert_array_equal(a.obstacles.segments, b.obstacles.segments)
