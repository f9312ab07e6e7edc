"""A headless animation of the robot's view: q(x), LiDAR end points, tracks, imputed people.

One :class:`matplotlib.figure.Figure` with an Agg canvas is built once and its artists are updated
frame by frame (image data, collection offsets, text positions), never rebuilt, so a few hundred
frames take seconds. The view is a square of ``2 * view_half_m`` metres centred on the robot,
world-aligned (north up; the robot's heading is its triangle's tip). Nothing here touches
``pyplot``.

What is drawn, bottom to top:

* q(x) (``OccupancyGrid.q``, paper Eq. product_p(ties)) as an image on its own grid, colour scale
  fixed to [0, 1] so shades compare across frames, with a colour bar;
* walls (``Obstacles``), black lines, as in :mod:`socialfg.plotting.scene`;
* LiDAR end points with a return, small grey dots;
* ground-truth people when known (simulated robots only), thin black rings;
* the last :data:`TRAIL_S` seconds of each current track, a thin line in its state's colour;
* tracks as filled circles coloured by :class:`~socialfg.types.TrackStatus`
  (:data:`TRACK_COLORS`), each with its id as a small label;
* imputed people (the best hypothesis' virtual agents) as hollow orange rings
  (``VIRTUAL_COLOR``, as in :func:`~socialfg.plotting.plot_hypothesis`);
* the robot as a green triangle pointing along its heading (``ROBOT_COLOR``).

Formats by suffix: ``.mp4`` (H.264 ``libx264``, ``yuv420p``, through imageio's ffmpeg plugin and
the ffmpeg binary that ``imageio-ffmpeg`` ships) and ``.gif`` (Pillow). Files are written to a
temporary file in the target folder, then renamed; a failure removes the temporary file.
"""
from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.colors import Normalize, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from numpy.typing import NDArray

from socialfg.atomic import atomic_path
from socialfg.errors import InputError, ShapeError
from socialfg.plotting.report import save_figure
from socialfg.plotting.scene import (
    DETECTION_COLOR,
    ROBOT_COLOR,
    VIRTUAL_COLOR,
    VISIBLE_COLOR,
    WALL_COLOR,
    _draw_obstacles,
    grid_extent,
)
from socialfg.types import Obstacles, OccupancyGrid, TrackStatus

log = logging.getLogger(__name__)

#: Track colour per :class:`TrackStatus` code: confirmed = seen now (the scene's "visible" blue).
TRACK_COLORS: dict[int, str] = {
    TrackStatus.TENTATIVE: "tab:gray",
    TrackStatus.CONFIRMED: VISIBLE_COLOR,
    TrackStatus.COASTING: "tab:cyan",
    TrackStatus.BRIDGED: "tab:olive",
}
_STATE_NAMES = {TrackStatus.CONFIRMED: "confirmed", TrackStatus.COASTING: "coasting",
                TrackStatus.BRIDGED: "bridged", TrackStatus.TENTATIVE: "tentative"}
#: Colour map of q(x): white at 0 so dots and circles stay readable on top.
Q_CMAP = "Purples"
#: Seconds of history drawn behind each track.
TRAIL_S = 1.0
#: Drawn radii, metres (data units: they scale with the view).
PERSON_RADIUS_M = 0.25
ROBOT_LENGTH_M = 0.6
#: Suffixes :func:`write_animation` writes.
FORMATS: tuple[str, ...] = (".mp4", ".gif")
# Figure size in inches before rounding to even pixel counts (H.264 with yuv420p needs even sizes).
_FIG_IN = (9.0, 6.5)


def _float_array(name: str, value, shape: tuple[int, ...]) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=np.float64)
    if a.size == 0 and len(shape) == 2:
        a = a.reshape(0, shape[1])
    if a.ndim != len(shape) or any(s != -1 and s != n for s, n in zip(shape, a.shape)):
        raise ShapeError(f"AnimationFrame.{name}: expected shape {shape} (-1 = any), found {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"AnimationFrame.{name}: contains NaN or inf")
    a = a.copy()
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True)
class AnimationFrame:
    """What the animation shows at one time step (the robot's estimate, plus truth when known).

    Attributes:
        t: seconds; non-decreasing over an animation.
        robot_pose: (3,) float64, x, y metres and theta radians, world frame.
        scan_points: (R', 2) float64, metres, world frame, LiDAR end points with a return.
        track_pos: (K, 2) float64, metres, world frame.
        track_id: (K,) int64 track ids (trails follow an id across frames).
        track_state: (K,) int8 :class:`~socialfg.types.TrackStatus` codes (colour of each track).
        occupancy: q(x) on its grid; ``None`` draws no map.
        imputed_pos: (V, 2) float64, metres, world frame, virtual agents of the best hypothesis.
        gt_pos: (P, 2) float64, metres, world frame, ground-truth people (simulated robots only);
            ``None`` when unknown.
    Raises:
        ShapeError: a field of the wrong shape, non-finite values, repeated track ids or an
            unknown state code.
    """

    t: float
    robot_pose: NDArray
    scan_points: NDArray
    track_pos: NDArray
    track_id: NDArray
    track_state: NDArray
    occupancy: OccupancyGrid | None
    imputed_pos: NDArray
    gt_pos: NDArray | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.t):
            raise ShapeError(f"AnimationFrame.t: expected a finite time, found {self.t}")
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "robot_pose", _float_array("robot_pose", np.reshape(self.robot_pose, -1), (3,)))
        object.__setattr__(self, "scan_points", _float_array("scan_points", self.scan_points, (-1, 2)))
        pos = _float_array("track_pos", self.track_pos, (-1, 2))
        object.__setattr__(self, "track_pos", pos)
        k = len(pos)
        ids = np.asarray(self.track_id).reshape(-1)
        state = np.asarray(self.track_state).reshape(-1)
        if ids.shape != (k,) or (k and ids.dtype.kind not in "iu"):
            raise ShapeError(f"AnimationFrame.track_id: expected ({k},) integers, found {ids.shape} {ids.dtype}")
        if state.shape != (k,) or (k and state.dtype.kind not in "iu"):
            raise ShapeError(f"AnimationFrame.track_state: expected ({k},) int8, found {state.shape} {state.dtype}")
        if len(np.unique(ids)) != k:
            raise ShapeError("AnimationFrame.track_id: ids are not unique within the frame")
        unknown = set(state.tolist()) - set(TRACK_COLORS)
        if unknown:
            raise ShapeError(f"AnimationFrame.track_state: unknown TrackStatus codes {sorted(unknown)}; "
                             f"expected {sorted(TRACK_COLORS)}")
        for name, arr, dtype in (("track_id", ids, np.int64), ("track_state", state, np.int8)):
            arr = arr.astype(dtype)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "imputed_pos", _float_array("imputed_pos", self.imputed_pos, (-1, 2)))
        if self.gt_pos is not None:
            object.__setattr__(self, "gt_pos", _float_array("gt_pos", self.gt_pos, (-1, 2)))


def _even_figsize(dpi: float) -> tuple[float, float]:
    """Figure inches whose pixel size at ``dpi`` is even in both directions."""
    w, h = (2 * max(1, round(s * dpi / 2)) for s in _FIG_IN)
    return w / dpi, h / dpi


def _robot_triangle(pose: NDArray) -> NDArray:
    """(3, 2) world-frame corners of the robot's triangle, tip along the heading."""
    x, y, th = pose
    half = 0.5 * ROBOT_LENGTH_M
    local = np.array([[half, 0.0], [-half, 0.7 * half], [-half, -0.7 * half]])
    c, s = np.cos(th), np.sin(th)
    return local @ np.array([[c, s], [-s, c]]) + [x, y]


def _set_disks(coll: EllipseCollection, pos: NDArray, diameter: float, colors=None) -> None:
    """Move a collection of circles; hidden when empty (an empty collection would draw one)."""
    n = len(pos)
    coll.set_visible(n > 0)
    if n == 0:
        return
    coll.set_offsets(pos)
    coll.set_widths(np.full(n, diameter))
    coll.set_heights(np.full(n, diameter))
    coll.set_angles(np.zeros(n))
    if colors is not None:
        coll.set_facecolor(colors)
        coll.set_edgecolor(colors)


class _Animator:
    """The figure and its artists; :meth:`show` moves them to a frame, :meth:`rgb` renders."""

    def __init__(self, *, obstacles: Obstacles | None, view_half_m: float, title: str, dpi: float) -> None:
        self.view_half_m = float(view_half_m)
        self.title = title
        self.fig = Figure(figsize=_even_figsize(dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        fw, fh = self.fig.get_size_inches()
        # A square map axes on the left, a colour bar beside it, the legend on the right. Fixed
        # rectangles: a layout engine would re-run at every draw.
        side_in, left, bottom = 0.82 * fh, 0.075, 0.09
        w = side_in / fw
        ax = self.ax = self.fig.add_axes((left, bottom, w, side_in / fh))
        cax = self.fig.add_axes((left + w + 0.015, bottom, 0.018, side_in / fh))
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        # Fixed label places: otherwise each draw measures every tick label to place them.
        ax.xaxis.set_label_coords(0.5, -0.06)
        ax.yaxis.set_label_coords(-0.075, 0.5)
        ax.tick_params(labelsize="small")
        # An explicit y turns off matplotlib's per-draw search for a title position.
        self._title = ax.set_title(title, fontsize="medium", y=1.0, pad=6.0)

        self.q_image = ax.imshow(np.zeros((2, 2)), cmap=Q_CMAP, norm=Normalize(0.0, 1.0), origin="lower",
                                 extent=(0.0, 1.0, 0.0, 1.0), interpolation="nearest", zorder=0)
        self.q_image.set_visible(False)
        self.fig.colorbar(self.q_image, cax=cax, label="q(x) = p(o(x)=1 | Z)")
        _draw_obstacles(ax, obstacles)
        self.scan = ax.scatter(np.zeros(1), np.zeros(1), s=2.0, c="dimgray", linewidths=0, zorder=2)

        def disks(**kw) -> EllipseCollection:
            coll = EllipseCollection(np.ones(1), np.ones(1), np.zeros(1), units="xy", offsets=np.zeros((1, 2)),
                                     offset_transform=ax.transData, **kw)
            ax.add_collection(coll)
            coll.set_visible(False)
            return coll

        self.gt = disks(facecolors="none", edgecolors=DETECTION_COLOR, linewidths=0.7, zorder=3)
        self.trails = LineCollection([], linewidths=1.0, alpha=0.8, zorder=4)
        ax.add_collection(self.trails)
        self.tracks = disks(linewidths=0.8, zorder=5)
        self.imputed = disks(facecolors="none", edgecolors=VIRTUAL_COLOR, linewidths=1.6, zorder=6)
        self.robot = Polygon(np.zeros((3, 2)), closed=True, facecolor=ROBOT_COLOR, edgecolor="darkgreen",
                             linewidth=0.8, zorder=8)
        ax.add_patch(self.robot)
        self.labels: list = []  # a pool of Text artists, grown on demand, reused across frames
        self._state_rgba = {code: to_rgba(c) for code, c in TRACK_COLORS.items()}
        self._history: dict[int, list[tuple[float, float, float]]] = {}
        self._t_last = -np.inf

        handles = [Line2D([], [], marker="o", ls="", mfc=TRACK_COLORS[code], mec=TRACK_COLORS[code],
                          label=f"track, {name}") for code, name in _STATE_NAMES.items()]
        handles += [Line2D([], [], marker="o", ls="", mfc="none", mec=VIRTUAL_COLOR, mew=1.6, label="imputed person"),
                    Line2D([], [], marker="o", ls="", mfc="none", mec=DETECTION_COLOR, label="ground truth"),
                    Line2D([], [], marker=".", ls="", color="dimgray", label="LiDAR return"),
                    Line2D([], [], marker="^", ls="", mfc=ROBOT_COLOR, mec="darkgreen", label="robot")]
        if obstacles is not None and len(obstacles.segments):
            handles.append(Line2D([], [], color=WALL_COLOR, lw=2.0, label="wall"))
        self.fig.legend(handles=handles, loc="center left", bbox_to_anchor=(left + w + 0.085, 0.5),
                        fontsize="small", frameon=False)
        self._background = None  # the static rest of the figure (legend, colour bar), drawn once

    def _static_background(self):
        """Draw everything but the map axes once and keep the pixels (blitting, Agg only)."""
        self.ax.set_animated(True)  # Figure.draw skips animated artists
        try:
            self.canvas.draw()
            return self.canvas.copy_from_bbox(self.fig.bbox)
        finally:
            self.ax.set_animated(False)

    def _trail_segments(self, f: AnimationFrame) -> list[NDArray]:
        """Append this frame to each track's history; (n, 2) paths of the last TRAIL_S seconds."""
        t0 = f.t - TRAIL_S
        for tid, (x, y) in zip(f.track_id.tolist(), f.track_pos.tolist()):
            self._history.setdefault(tid, []).append((f.t, x, y))
        segments = []
        for tid in list(self._history):
            h = [p for p in self._history[tid] if p[0] >= t0 - 1e-9]
            if h:
                self._history[tid] = h
            else:
                del self._history[tid]
        for tid in f.track_id.tolist():
            h = self._history.get(tid, [])
            segments.append(np.array([(x, y) for _, x, y in h]).reshape(-1, 2))
        return segments

    def show(self, f: AnimationFrame) -> None:
        """Move every artist to frame ``f`` (keeps the trail history: call in time order)."""
        if f.t < self._t_last:
            raise InputError(f"animation: frames must be in time order; t = {f.t} after {self._t_last}")
        self._t_last = f.t
        x, y = float(f.robot_pose[0]), float(f.robot_pose[1])
        h = self.view_half_m
        self.ax.set_xlim(x - h, x + h)
        self.ax.set_ylim(y - h, y + h)
        self._title.set_text(f"{self.title}   t = {f.t:.2f} s".strip())

        if f.occupancy is not None:
            self.q_image.set_data(f.occupancy.q)
            self.q_image.set_extent(grid_extent(f.occupancy.grid))
        self.q_image.set_visible(f.occupancy is not None)

        self.scan.set_offsets(f.scan_points if len(f.scan_points) else np.zeros((0, 2)))
        self.scan.set_visible(len(f.scan_points) > 0)
        _set_disks(self.gt, f.gt_pos if f.gt_pos is not None else np.zeros((0, 2)), 2 * PERSON_RADIUS_M + 0.12)
        colors = np.array([self._state_rgba[s] for s in f.track_state.tolist()]).reshape(-1, 4)
        _set_disks(self.tracks, f.track_pos, 2 * PERSON_RADIUS_M, colors)
        _set_disks(self.imputed, f.imputed_pos, 2 * PERSON_RADIUS_M)

        segments = self._trail_segments(f)
        self.trails.set_segments(segments)
        self.trails.set_color(colors if len(colors) else "none")

        k = len(f.track_id)
        while len(self.labels) < k:
            self.labels.append(self.ax.text(0.0, 0.0, "", fontsize=7, color=DETECTION_COLOR, clip_on=True,
                                            ha="left", va="bottom", zorder=7))
        for i, label in enumerate(self.labels):
            if i < k:
                px, py = f.track_pos[i]
                label.set_position((px + 0.8 * PERSON_RADIUS_M, py + 0.8 * PERSON_RADIUS_M))
                label.set_text(str(int(f.track_id[i])))
            label.set_visible(i < k)

        self.robot.set_xy(_robot_triangle(f.robot_pose))

    def rgb(self) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 of the current frame, H and W even.

        Only the map axes changes between frames: the legend and the colour bar (a third of the
        drawing time) are drawn once, and each frame restores them and draws the axes on top.
        """
        if self._background is None:
            self._background = self._static_background()
        self.canvas.restore_region(self._background)
        self.fig.draw_artist(self.ax)
        a = np.asarray(self.canvas.buffer_rgba())
        h, w = a.shape[0] // 2 * 2, a.shape[1] // 2 * 2  # guards against Agg's size truncation
        return np.ascontiguousarray(a[:h, :w, :3])


def _check_positive(where: str, **values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{where}: {name} must be > 0, found {v}")


def render_frames(frames: Iterable[AnimationFrame], *, obstacles: Obstacles | None = None,
                  view_half_m: float = 8.0, title: str = "", dpi: float = 80) -> Iterator[NDArray[np.uint8]]:
    """Render frames one by one on a single reused figure (what the writers encode).

    Args:
        frames: in time order.
        obstacles: walls drawn in every frame; ``None`` draws none.
        view_half_m: metres; the view is a square of twice this side centred on the robot.
        title: shown above the map, followed by the frame's time.
        dpi: dots per inch of the 9 x 6.5 in figure (80: 720 x 520 pixels).
    Yields:
        (H, W, 3) uint8 RGB images of one size, H and W even.
    Raises:
        InputError: a non-positive option, or frames out of time order.
    """
    _check_positive("render_frames", view_half_m=view_half_m, dpi=dpi)
    anim = _Animator(obstacles=obstacles, view_half_m=view_half_m, title=title, dpi=dpi)
    for f in frames:
        anim.show(f)
        yield anim.rgb()


@contextlib.contextmanager
def _atomic_path(out: Path) -> Iterator[Path]:
    """A temp path beside ``out`` with the same suffix (ffmpeg picks the container from it),
    renamed over ``out`` on success and removed on any failure."""
    with atomic_path(out, out.suffix) as tmp:
        yield tmp


def _write_mp4(path: Path, images: Iterator[NDArray[np.uint8]], fps: float) -> int:
    import imageio.v2 as imageio

    n = 0
    # macro_block_size 2: our sizes are already even; imageio's default 16 would resize (and warn).
    # Preset veryfast: a quarter of x264's default "medium" encoding time (7 against 30 ms a frame
    # at 720 x 520) for a file ~6 % larger; plots compress well either way.
    writer = imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                                macro_block_size=2, quality=6, ffmpeg_log_level="error",
                                output_params=["-preset", "veryfast"])
    try:
        for rgb in images:
            writer.append_data(rgb)
            n += 1
    finally:
        writer.close()
    return n


def _write_gif(path: Path, images: Iterator[NDArray[np.uint8]], fps: float) -> int:
    from PIL import Image

    # Each frame becomes a paletted image at once (1 byte per pixel): 240 frames at 720 x 520 hold
    # ~90 MB, a third of the RGB frames that report.write_gif would keep. Fast octree: 3 ms a
    # frame against 27 ms for median cut, a third of the file size, ~3/255 mean colour error.
    pal = [Image.fromarray(rgb).quantize(colors=256, method=Image.Quantize.FASTOCTREE) for rgb in images]
    with open(path, "wb") as fh:
        pal[0].save(fh, format="GIF", save_all=True, append_images=pal[1:], duration=int(round(1000.0 / fps)),
                    loop=0)
    return len(pal)


def write_animation(path: str | os.PathLike, frames: Sequence[AnimationFrame], *, fps: float = 10.0,
                    obstacles: Obstacles | None = None, view_half_m: float = 8.0, title: str = "",
                    dpi: int = 80) -> Path:
    """Write an animation of the robot's view, atomically; the format comes from the suffix.

    Args:
        path: ``.mp4`` (H.264, yuv420p) or ``.gif``; parent folders are created.
        frames: in time order (see :class:`AnimationFrame`).
        fps: frames per second of the file (GIF stores delays in 1/100 s: 10 ms steps).
        obstacles: walls drawn in every frame; ``None`` draws none.
        view_half_m: metres; the view is a square of twice this side centred on the robot.
        title: shown above the map, followed by each frame's time.
        dpi: dots per inch of the 9 x 6.5 in figure (80: 720 x 520 pixels, sizes kept even).
    Returns:
        The path written.
    Raises:
        InputError: another suffix (the message names it and the choices), no frames, a
            non-positive option, or frames out of time order.

    Choice: Pillow merges a GIF frame identical to the previous one into it (longer delay), so a
    GIF may hold fewer frames than given when nothing changes, the time label included.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"write_animation: {out}: unsupported suffix {out.suffix!r}; expected one of {list(FORMATS)}")
    if len(frames) == 0:
        raise InputError("write_animation: frames is empty")
    _check_positive("write_animation", fps=fps, view_half_m=view_half_m, dpi=dpi)
    images = render_frames(frames, obstacles=obstacles, view_half_m=view_half_m, title=title, dpi=dpi)
    with _atomic_path(out) as tmp:
        n = (_write_mp4 if suffix == ".mp4" else _write_gif)(tmp, images, float(fps))
    log.debug("wrote %d frames to %s", n, out)
    return out


def write_frame_png(path: str | os.PathLike, frames: Sequence[AnimationFrame], *, index: int = 0,
                    obstacles: Obstacles | None = None, view_half_m: float = 8.0, title: str = "",
                    dpi: int = 80) -> Path:
    """Save one frame of the animation as a PNG (e.g. for a README), atomically.

    The frames before ``index`` are replayed without drawing, so the trails look as in the video.

    Args:
        path: output ``.png``.
        frames: the animation's frames, in time order.
        index: which frame (negative counts from the end, as in Python).
        obstacles, view_half_m, title, dpi: as in :func:`write_animation`.
    Returns:
        The path written.
    Raises:
        InputError: a suffix other than ``.png``, ``index`` out of range, a non-positive option.
    """
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise InputError(f"write_frame_png: {out}: unsupported suffix {out.suffix!r}; expected '.png'")
    n = len(frames)
    if not -n <= index < n:
        raise InputError(f"write_frame_png: index {index} out of range for {n} frames")
    _check_positive("write_frame_png", view_half_m=view_half_m, dpi=dpi)
    anim = _Animator(obstacles=obstacles, view_half_m=view_half_m, title=title, dpi=dpi)
    for f in frames[: index % n + 1]:
        anim.show(f)
    return save_figure(anim.fig, out, dpi=dpi)
