"""PedPy export: TrajectoryData in memory, the text format round trip, errors."""
import os
import sys

import numpy as np
import pandas as pd
import pytest

from socialfg.errors import InputError, ShapeError
from socialfg.io.pedpy import PEDPY_MISSING, to_pedpy, write_pedpy_txt

pedpy = pytest.importorskip("pedpy")

FPS = 10.0


@pytest.fixture
def table():
    """Track 4 walks along +x at 1 m/s for 6 scans; track 2 stands still from scan 2 to 4;
    rows deliberately out of order, with awkward floats."""
    k = np.arange(6)
    rows = {
        "scan_index": np.r_[k, [2, 3, 4]],
        "track_id": np.r_[np.full(6, 4), [2, 2, 2]],
        "x": np.r_[0.1 * k + 1 / 3, [-2.5, -2.5, -2.5]],
        "y": np.r_[np.full(6, 1e-7), [np.pi, np.pi, np.pi]],
        "status": np.ones(9, dtype=np.int8),  # extra columns are ignored
    }
    order = np.random.default_rng(0).permutation(9)
    return {c: v[order] for c, v in rows.items()}


def expected_frame(table):
    df = pd.DataFrame({"id": table["track_id"], "frame": table["scan_index"],
                       "x": table["x"], "y": table["y"]})
    return df.sort_values(["frame", "id"]).reset_index(drop=True).astype(
        {"id": "int64", "frame": "int64"})


def test_to_pedpy_rows(table):
    traj = to_pedpy(table, frame_rate=FPS)
    assert isinstance(traj, pedpy.TrajectoryData)
    assert traj.frame_rate == FPS
    assert traj.number_pedestrians == 2 and traj.frame_range == (0, 5)
    assert list(traj.data.columns) == ["id", "frame", "x", "y", "point"]
    pd.testing.assert_frame_equal(traj.data[["id", "frame", "x", "y"]], expected_frame(table))
    assert traj.data.point[0].x == traj.data.x[0]  # PedPy's shapely points


def test_dataframe_input_is_the_same(table):
    a = to_pedpy(table, frame_rate=FPS).data.drop(columns="point")
    b = to_pedpy(pd.DataFrame(table), frame_rate=FPS).data.drop(columns="point")
    pd.testing.assert_frame_equal(a, b)


def test_txt_round_trip_through_pedpy(table, tmp_path):
    path = write_pedpy_txt(tmp_path / "out" / "tracks.txt", table, frame_rate=FPS)
    assert path == tmp_path / "out" / "tracks.txt"
    assert os.listdir(path.parent) == ["tracks.txt"]  # no temp file left
    back = pedpy.load_trajectory_from_txt(trajectory_file=path)
    assert back.frame_rate == FPS
    pd.testing.assert_frame_equal(back.data[["id", "frame", "x", "y"]], expected_frame(table))
    text = path.read_text()
    assert text.startswith("# description") and "# framerate: 10.0\n" in text
    # The header's unit agrees with an explicit metre default (PedPy raises on a conflict).
    pedpy.load_trajectory_from_txt(trajectory_file=path, default_unit=pedpy.TrajectoryUnit.METER,
                                   default_frame_rate=FPS)


def test_odd_frame_rate_survives_the_text(table, tmp_path):
    fps = 1 / 0.0667
    back = pedpy.load_trajectory_from_txt(
        trajectory_file=write_pedpy_txt(tmp_path / "t.txt", table, frame_rate=fps))
    assert back.frame_rate == fps


def test_pedpy_speed_runs_on_the_result(table):
    traj = to_pedpy(table, frame_rate=FPS)
    speed = pedpy.compute_individual_speed(traj_data=traj, frame_step=1)
    walker = speed[speed.id == 4]
    stander = speed[speed.id == 2]
    assert len(walker) == 4  # BORDER_EXCLUDE drops the first and last frame
    np.testing.assert_allclose(walker.speed, 1.0)  # 0.1 m per scan at 10 scans/s
    np.testing.assert_allclose(stander.speed, 0.0)


def test_missing_pedpy_names_the_extra(monkeypatch, table):
    monkeypatch.setitem(sys.modules, "pedpy", None)  # makes `import pedpy` raise ImportError
    with pytest.raises(InputError) as err:
        to_pedpy(table, frame_rate=FPS)
    assert str(err.value) == PEDPY_MISSING
    assert str(err.value) == "PedPy export needs the optional dependency: pip install 'socialfg[pedpy]'"
    assert isinstance(err.value.__cause__, ImportError)


def test_bad_tables(table, tmp_path):
    bad = dict(table)
    del bad["y"]
    with pytest.raises(InputError, match=r"lacks column\(s\) \['y'\]"):
        to_pedpy(bad, frame_rate=FPS)
    dup = {c: np.r_[v, v[:1]] for c, v in table.items()}
    with pytest.raises(InputError, match="appears twice in scan"):
        write_pedpy_txt(tmp_path / "dup.txt", dup, frame_rate=FPS)
    nan = dict(table, x=np.where(np.arange(9) == 3, np.nan, table["x"]))
    with pytest.raises(ShapeError, match="NaN"):
        to_pedpy(nan, frame_rate=FPS)
    with pytest.raises(ShapeError, match="different lengths"):
        to_pedpy(dict(table, x=table["x"][:-1]), frame_rate=FPS)
    with pytest.raises(ShapeError, match="integers"):
        to_pedpy(dict(table, track_id=table["track_id"] + 0.5), frame_rate=FPS)
    with pytest.raises(ShapeError, match=">= 0"):
        to_pedpy(dict(table, scan_index=table["scan_index"] - 1), frame_rate=FPS)
    with pytest.raises(InputError, match="no rows"):
        write_pedpy_txt(tmp_path / "empty.txt", {c: v[:0] for c, v in table.items()}, frame_rate=FPS)
    with pytest.raises(InputError, match="frame_rate"):
        to_pedpy(table, frame_rate=0.0)
    assert os.listdir(tmp_path) == []  # nothing written for a refused table


def test_failed_write_leaves_no_temp_file(table, tmp_path, monkeypatch):
    target = tmp_path / "tracks.txt"
    target.write_text("old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_pedpy_txt(target, table, frame_rate=FPS)
    assert os.listdir(tmp_path) == ["tracks.txt"] and target.read_text() == "old"
