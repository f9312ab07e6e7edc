"""The robot-view animation: MP4 / GIF / PNG written and read back, where things are drawn, errors."""
from __future__ import annotations

import os
from collections.abc import Sequence

import imageio.v2 as imageio
import numpy as np
import pytest
from matplotlib.colors import to_rgb

from socialfg.errors import InputError, ShapeError
from socialfg.plotting.animation import (
    TRACK_COLORS,
    AnimationFrame,
    render_frames,
    write_animation,
    write_frame_png,
)
from socialfg.plotting.scene import ROBOT_COLOR
from socialfg.types import GridSpec, Obstacles, OccupancyGrid, TrackStatus

H, W = 520, 720  # pixels at the default 80 dpi
C, K, B = TrackStatus.CONFIRMED, TrackStatus.COASTING, TrackStatus.BRIDGED


def read_back(path) -> np.ndarray:
    """(n, H, W, 3) uint8 frames decoded by imageio (ffmpeg for MP4, Pillow for GIF)."""
    with imageio.get_reader(path) as reader:  # closes ffmpeg's pipes (mimread leaves them open)
        return np.stack([np.asarray(f)[..., :3] for f in reader])


def rgb255(color: str) -> np.ndarray:
    return np.round(np.array(to_rgb(color)) * 255).astype(np.uint8)


def frame(t: float, *, pose=(0.0, 0.0, 0.0), tracks=(), q: float | None = 0.2, scan=True, gt=True):
    """A frame with ``tracks`` = [(x, y, id, state)] relative to the robot."""
    pose = np.asarray(pose, dtype=float)
    tr = np.array([(x, y) for x, y, _, _ in tracks]).reshape(-1, 2) + pose[:2]
    ang = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    pts = pose[:2] + 5.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1) if scan else np.zeros((0, 2))
    occ = None
    if q is not None:
        grid = GridSpec(pose[:2] - 8.0, 4.0, (64, 64))
        occ = OccupancyGrid(grid, np.full(grid.shape, q))
    return AnimationFrame(
        t=t, robot_pose=pose, scan_points=pts, track_pos=tr,
        track_id=np.array([i for _, _, i, _ in tracks], dtype=np.int64),
        track_state=np.array([s for _, _, _, s in tracks], dtype=np.int8), occupancy=occ,
        imputed_pos=pose[:2] + [[-2.0, -2.0]], gt_pos=tr + 0.05 if gt else None)


@pytest.fixture(scope="module")
def walk() -> list[AnimationFrame]:
    """Five frames: the robot drives along x past two tracks, one of which starts coasting."""
    out = []
    for k in range(5):
        pose = (0.5 * k, 0.0, 0.1 * k)
        out.append(frame(0.1 * k, pose=pose, tracks=[(2.0 - 0.4 * k, 1.0, 1, C), (3.0, -1.0, 7, C if k < 3 else K)]))
    return out


# imageio's ffmpeg *reader* leaves its pipes to the garbage collector (a ResourceWarning under -W error).
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_written_and_read_back(walk, tmp_path, suffix):
    path = write_animation(tmp_path / "sub" / f"view{suffix}", walk, fps=5.0, title="robot 3",
                           obstacles=Obstacles(np.array([[[-5.0, 3.0], [10.0, 3.0]]])))
    assert path == tmp_path / "sub" / f"view{suffix}"
    assert os.listdir(path.parent) == [path.name]  # no temp file left
    back = read_back(path)
    assert back.shape == (5, H, W, 3)
    rendered = np.stack(list(render_frames(walk, title="robot 3",
                                           obstacles=Obstacles(np.array([[[-5.0, 3.0], [10.0, 3.0]]])))))
    # Lossy codecs (GIF palette, H.264 4:2:0) stay close to what was rendered.
    assert np.abs(back.astype(int) - rendered).mean() < 8.0


def test_tracks_are_drawn_where_they_are(tmp_path):
    # One empty frame, then three tracks around the robot (white background: no q(x)).
    tracks = [(3.0, 0.0, 1, C), (0.0, 3.0, 2, K), (-3.0, 0.0, 3, B)]
    empty, full = frame(0.0, q=None, scan=False, gt=False), frame(0.1, tracks=tracks, q=None, scan=False, gt=False)
    img_e, img_a = render_frames([empty, full])
    assert img_a.shape == (H, W, 3)

    def centroid(code) -> np.ndarray:
        col = rgb255(TRACK_COLORS[code])
        new = np.all(img_a == col, axis=-1) & ~np.all(img_e == col, axis=-1)  # the legend is in both
        rows, cols = np.nonzero(new)
        assert len(rows) > 30, code  # a disc of 0.25 m at ~26 px/m: ~140 px
        return np.array([cols.mean(), rows.mean()])

    right, up, left = centroid(C), centroid(K), centroid(B)
    px_per_m = (right[0] - left[0]) / 6.0
    assert 420 / 16 * 0.9 < px_per_m < 420 / 16 * 1.1  # a 16 m view over a ~420 px square axes
    assert abs(right[1] - left[1]) < 1.5  # same row
    mid = (right + left) / 2
    assert abs(up[0] - mid[0]) < 1.5  # straight above the robot
    assert (mid[1] - up[1]) / px_per_m == pytest.approx(3.0, abs=0.1)  # 3 m up = fewer rows
    # The robot's triangle sits between them (the view is centred on the robot).
    green = np.all(img_a == rgb255(ROBOT_COLOR), axis=-1)
    rows, cols = np.nonzero(green)
    near = np.hypot(cols - mid[0], rows - mid[1]) < 12
    assert near.sum() > 20
    # The same place in the empty frame is background.
    x, y = np.round(right).astype(int)
    assert np.all(img_e[y, x] == 255) and np.all(img_a[y, x] == rgb255(TRACK_COLORS[C]))

    # And it survives GIF encoding at that pixel.
    path = write_animation(tmp_path / "a.gif", [empty, full])
    back = read_back(path)
    assert len(back) == 2
    assert np.abs(back[1][y, x, :3].astype(int) - rgb255(TRACK_COLORS[C])).max() < 30
    assert np.abs(back[0][y, x, :3].astype(int) - 255).max() < 30


def test_occupancy_darkens_the_map():
    img0, img1 = render_frames([frame(0.0, q=0.0, scan=False), frame(0.1, q=1.0, scan=False)])
    assert img1.mean() < img0.mean() - 20


def test_png_of_one_frame(walk, tmp_path):
    path = write_frame_png(tmp_path / "frame.png", walk, index=-1, title="README")
    assert os.listdir(tmp_path) == ["frame.png"]
    png = imageio.imread(path)
    assert png.shape[:2] == (H, W)
    # The PNG (a full savefig) is pixel for pixel the last frame of the video (drawn by blitting).
    last = list(render_frames(walk, title="README"))[-1]
    assert np.array_equal(png[..., :3], last)
    with pytest.raises(InputError, match="out of range"):
        write_frame_png(tmp_path / "x.png", walk, index=5)
    with pytest.raises(InputError, match="'.jpg'"):
        write_frame_png(tmp_path / "x.jpg", walk)


def test_bad_suffix_and_options(walk, tmp_path):
    with pytest.raises(InputError, match=r"unsupported suffix '\.avi'; expected one of \['\.mp4', '\.gif'\]"):
        write_animation(tmp_path / "view.avi", walk)
    with pytest.raises(InputError, match="suffix ''"):
        write_animation(tmp_path / "view", walk)
    with pytest.raises(InputError, match="frames is empty"):
        write_animation(tmp_path / "view.gif", [])
    with pytest.raises(InputError, match="fps must be > 0"):
        write_animation(tmp_path / "view.gif", walk, fps=0.0)
    with pytest.raises(InputError, match="time order"):
        write_animation(tmp_path / "view.gif", walk[::-1])
    assert os.listdir(tmp_path) == []


class Failing(Sequence):
    """Frames whose third one cannot be produced (e.g. a reader that breaks mid-recording)."""

    def __init__(self, frames):
        self.frames = frames

    def __len__(self):
        return len(self.frames)

    def __getitem__(self, i):
        if i == 2:
            raise RuntimeError("recording broken")
        return self.frames[i]


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_failure_leaves_no_temp_file(walk, tmp_path, suffix):
    target = tmp_path / f"view{suffix}"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="recording broken"):
        write_animation(target, Failing(walk))
    assert os.listdir(tmp_path) == [target.name] and target.read_bytes() == b"old"


def test_frame_checks():
    f = frame(0.0, tracks=[(1.0, 0.0, 4, C)])
    assert f.track_id.dtype == np.int64 and f.track_state.dtype == np.int8
    assert not f.track_pos.flags.writeable
    with pytest.raises(ShapeError, match="robot_pose"):
        AnimationFrame(0.0, np.zeros(2), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64),
                       np.zeros(0, np.int8), None, np.zeros((0, 2)))
    with pytest.raises(ShapeError, match="track_state: expected"):
        AnimationFrame(0.0, np.zeros(3), np.zeros((0, 2)), np.zeros((1, 2)), np.zeros(1, np.int64),
                       np.zeros(2, np.int8), None, np.zeros((0, 2)))
    with pytest.raises(ShapeError, match="unknown TrackStatus codes \\[9\\]"):
        AnimationFrame(0.0, np.zeros(3), np.zeros((0, 2)), np.zeros((1, 2)), np.zeros(1, np.int64),
                       np.full(1, 9, np.int8), None, np.zeros((0, 2)))
    with pytest.raises(ShapeError, match="not unique"):
        AnimationFrame(0.0, np.zeros(3), np.zeros((0, 2)), np.zeros((2, 2)), np.array([5, 5]),
                       np.ones(2, np.int8), None, np.zeros((0, 2)))
    with pytest.raises(ShapeError, match="scan_points: contains NaN"):
        AnimationFrame(0.0, np.zeros(3), np.full((1, 2), np.nan), np.zeros((0, 2)), np.zeros(0, np.int64),
                       np.zeros(0, np.int8), None, np.zeros((0, 2)))
