"""Track files: MOT text and Parquet round trips, atomic writes, clear errors."""
import numpy as np
import pytest

from socialfg.errors import DataFormatError
from socialfg.tracking import read_mot_tracks, read_parquet_tracks, write_mot_tracks, write_parquet_tracks
from socialfg.types import Tracks, TrackStatus


def _tracks(t, ids, pos, vel, status):
    k = len(ids)
    return Tracks(t, np.array(ids), np.array(pos, float).reshape(-1, 2), np.array(vel, float).reshape(-1, 2),
                  np.broadcast_to(np.eye(4), (k, 4, 4)), np.array(status, np.int8),
                  np.ones(k, np.int64), np.zeros(k))


@pytest.fixture
def seq():
    return [
        _tracks(0.0, [1, 2], [[1.25, -2.5], [3.0, 4.123456]], [[1.0, 0.0], [0.0, -1.0]],
                [TrackStatus.CONFIRMED, TrackStatus.COASTING]),
        _tracks(0.1, [], [], [], []),
        _tracks(0.2, [2], [[3.0, 4.0]], [[0.5, 0.5]], [TrackStatus.CONFIRMED]),
    ]


def test_mot_text_round_trip(tmp_path, seq):
    path = write_mot_tracks(tmp_path / "out" / "tracks.txt", seq)
    lines = path.read_text().splitlines()
    assert lines[0] == "1,1,1.000000,-2.750000,0.5,0.5,1,1.250000,-2.500000,-1"
    assert len(lines) == 3 and lines[2].startswith("3,2,")
    back = read_mot_tracks(path)
    np.testing.assert_array_equal(back["frame"], [1, 1, 3])
    np.testing.assert_array_equal(back["id"], [1, 2, 2])
    np.testing.assert_allclose(back["x"], [1.25, 3.0, 3.0])
    np.testing.assert_allclose(back["y"], [-2.5, 4.123456, 4.0])
    np.testing.assert_array_equal(back["status"], [TrackStatus.CONFIRMED, TrackStatus.COASTING,
                                                   TrackStatus.CONFIRMED])
    np.testing.assert_allclose(back["conf"], [1.0, 0.5, 1.0])
    np.testing.assert_allclose(back["bb_left"] + back["bb_width"] / 2, back["x"])
    assert [p.name for p in path.parent.iterdir()] == ["tracks.txt"]  # no temp file left


def test_parquet_round_trip_with_frames(tmp_path, seq):
    path = write_parquet_tracks(tmp_path / "tracks.parquet", seq, frames=[10, 11, 12])
    back = read_parquet_tracks(path)
    assert list(back) == ["frame", "t", "track_id", "x", "y", "vx", "vy", "status"]
    np.testing.assert_array_equal(back["frame"], [10, 10, 12])
    np.testing.assert_allclose(back["t"], [0.0, 0.0, 0.2])
    np.testing.assert_array_equal(back["track_id"], [1, 2, 2])
    np.testing.assert_array_equal(back["x"], [1.25, 3.0, 3.0])  # exact: binary floats
    np.testing.assert_array_equal(back["vy"], [0.0, -1.0, 0.5])
    assert back["status"].dtype == np.int8
    assert [p.name for p in tmp_path.iterdir()] == ["tracks.parquet"]


def test_empty_sequences_round_trip(tmp_path):
    assert len(read_mot_tracks(write_mot_tracks(tmp_path / "e.txt", []))["frame"]) == 0
    assert len(read_parquet_tracks(write_parquet_tracks(tmp_path / "e.parquet", []))["frame"]) == 0


def test_bad_files_name_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("1,1,0,0,0.5,0.5,1,0.25,0.25,-1\n1,2,0,0\n")
    with pytest.raises(DataFormatError, match=r"bad.txt, line 2: expected 10"):
        read_mot_tracks(bad)
    bad.write_text("1,1,0,0,0.5,0.5,x,0.25,0.25,-1\n")
    with pytest.raises(DataFormatError, match="line 1: non-numeric"):
        read_mot_tracks(bad)
    with pytest.raises(DataFormatError, match="cannot read"):
        read_mot_tracks(tmp_path / "missing.txt")
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(DataFormatError, match="junk.parquet"):
        read_parquet_tracks(tmp_path / "junk.parquet")
