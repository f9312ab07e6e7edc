"""Stanford Drone Dataset loader: bounding boxes in pixels, scaled to metres per scene/video."""
from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from socialfg.data._table import as_int, finish, read_text, scan_table
from socialfg.errors import DataFormatError, InputError
from socialfg.types import Trajectories

logger = logging.getLogger(__name__)

SDD_COLUMNS = ("track_id", "xmin", "ymin", "xmax", "ymax", "frame", "lost", "occluded", "generated", "label")
SDD_FPS = 30.0
SCALES_FILE = "estimated_scales.yaml"


def parse_simple_yaml(path: str | Path) -> dict:
    """Nested ``key: value`` mappings by indentation (the subset ``estimated_scales.yaml`` uses).

    Values are floats where they parse, else strings; ``#`` comments and blank lines are skipped.

    Raises:
        DataFormatError: a line without ``key:``, or indentation that matches no open mapping.
    """
    p = Path(path)
    text = read_text(p, layout="YAML mapping scene: video: scale: <m per pixel>")
    root: dict = {}
    stack: list[tuple[int, dict]] = [(-1, root)]
    for i, line in enumerate(text.splitlines()):
        body = line.split("#", 1)[0].rstrip()
        if not body.strip():
            continue
        indent = len(body) - len(body.lstrip())
        key, sep, value = body.strip().partition(":")
        if not sep or not key:
            raise DataFormatError(f"{p}: line {i + 1}: expected 'key: value', found {line.strip()!r}")
        while stack and indent <= stack[-1][0]:
            stack.pop()
        if not stack:
            raise DataFormatError(f"{p}: line {i + 1}: unexpected indentation")
        parent = stack[-1][1]
        value = value.strip()
        if value:
            try:
                parent[key.strip()] = float(value)
            except ValueError:
                parent[key.strip()] = value.strip("'\"")
        else:
            child: dict = {}
            parent[key.strip()] = child
            stack.append((indent, child))
    return root


def find_scales_yaml(annotation: Path) -> Path:
    """Walk up from an annotation file to the first folder holding ``estimated_scales.yaml``."""
    for d in annotation.resolve().parents:
        if (d / SCALES_FILE).is_file():
            return d / SCALES_FILE
    raise DataFormatError(f"{annotation}: no {SCALES_FILE} found in any parent folder "
                          f"(pass scales_yaml= or keep the SDD folder layout <root>/<scene>/<video>/annotations.txt)")


def sdd_scale(scales_yaml: str | Path, scene: str, video: str) -> float:
    """Metres per pixel of ``scene/video`` from ``estimated_scales.yaml``."""
    tree = parse_simple_yaml(scales_yaml)
    try:
        scale = tree[scene][video]["scale"]
    except (KeyError, TypeError) as exc:
        raise DataFormatError(f"{scales_yaml}: expected an entry {scene}: {video}: scale:, found none") from exc
    if not isinstance(scale, float) or not (np.isfinite(scale) and scale > 0):
        raise DataFormatError(f"{scales_yaml}: {scene}/{video} scale: expected a positive number, found {scale!r}")
    return scale


def load_sdd(path: str | Path, *, scales_yaml: str | Path | None = None,
             labels: Sequence[str] | None = ("Pedestrian",), sampling_rate: int = 6) -> Trajectories:
    """Read an SDD ``annotations.txt``: ``track_id xmin ymin xmax ymax frame lost occluded generated "label"``.

    Position = scale x box centre, with the scene/video scale (m per pixel) from
    ``estimated_scales.yaml``; scene and video are the annotation file's two parent folders
    (``.../hyang/video7/annotations.txt``). Rows with ``lost = 1`` (outside the view) are dropped,
    only ``labels`` are kept (``None`` = every label), and only frames with
    ``frame % sampling_rate == 0`` (6 -> 5 Hz, as in the paper's scripts). fps = 30 (video rate of
    the frame numbers); velocities by finite differences on the kept rows.

    Choice: image axes are kept (x right, y *down*), so the world frame is a mirror image of the
    ground; headings are still computed consistently from the velocities, and the robot simulation
    does not depend on handedness. Unlike OpenTraj we drop lost rows (they are extrapolated boxes
    outside the camera view, not observations). Rows may come in any order; the kept ones are
    sorted by (frame, track_id) (:func:`~socialfg.data._table.finish`).

    Args:
        path: the ``annotations.txt`` file.
        scales_yaml: default: found by walking up from ``path``.
        labels: agent classes to keep, without quotes; ``None`` keeps all.
        sampling_rate: keep every this-many-th video frame, >= 1.
    Returns:
        Trajectories in metres (image axes), fps 30.
    Raises:
        DataFormatError: missing/empty/garbled file or yaml, truncated rows, no scale entry, no row
            left after the filters, duplicate (frame, track_id) kept rows (naming both lines), a
            box centre beyond :data:`~socialfg.data._table.MAX_ABS_COORD_M` once in metres.
        InputError: ``sampling_rate`` < 1.
    """
    if isinstance(sampling_rate, bool) or not isinstance(sampling_rate, (int, np.integer)) or sampling_rate < 1:
        raise InputError(f"load_sdd: expected sampling_rate an integer >= 1, found {sampling_rate!r}")
    p = Path(path)
    text = read_text(p, layout="10 columns: " + " ".join(SDD_COLUMNS))
    values, strs = scan_table(p, text, SDD_COLUMNS, strings=(9,))
    lines = np.array([i + 1 for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.strip().startswith("#")])
    label = np.array([s[0].strip('"') for s in strs])
    track = as_int(p, values[:, 0], field="track_id", text=text)
    frame = as_int(p, values[:, 5], field="frame", text=text)
    lost = values[:, 6] != 0
    keep = ~lost & (frame % int(sampling_rate) == 0)
    if labels is not None:
        keep &= np.isin(label, list(labels))
    yaml_path = Path(scales_yaml) if scales_yaml is not None else find_scales_yaml(p)
    scene, video = p.resolve().parent.parent.name, p.resolve().parent.name
    scale = sdd_scale(yaml_path, scene, video)
    centre = np.stack([(values[:, 1] + values[:, 3]) / 2, (values[:, 2] + values[:, 4]) / 2], axis=1)
    logger.debug("%s: %d of %d rows kept (scale %.6g m/px)", p, int(keep.sum()), len(keep), scale)
    if not keep.any():  # else a scene without people, which fails far from the file
        raise DataFormatError(f"{p}: no data rows left of {len(keep)}: expected rows with lost = 0, label in "
                              f"{'any' if labels is None else list(labels)} and frame % {int(sampling_rate)} == 0")
    # the outlier bound applies in metres, to the kept rows only (a dropped row is never used)
    return finish(p, frame[keep], track[keep], scale * centre[keep], None, SDD_FPS, f"sdd:{p}",
                  lines=lines[keep], fields=("xmin/xmax", "ymin/ymax"))
