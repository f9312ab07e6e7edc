"""Format detection and :func:`load_scene`, the one entry point from a path to a :class:`Scene`."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from socialfg.config import DataConfig
from socialfg.data._table import missing_file
from socialfg.data.csv import load_csv
from socialfg.data.eth import load_eth
from socialfg.data.hermes import hermes_walls, load_hermes
from socialfg.data.kinematics import resample
from socialfg.data.obstacles import load_map_xml
from socialfg.data.sdd import load_sdd
from socialfg.data.split import training_part
from socialfg.data.ucy import load_ucy_scene
from socialfg.errors import DataFormatError
from socialfg.types import Obstacles, Scene

logger = logging.getLogger(__name__)

FORMATS = ("eth", "ucy", "hermes", "sdd", "csv")
# Files looked for inside a directory, in order. Choice: the original UCY splines come before the
# derived obsmat.txt shipped beside them (zara*/ hold both).
DIR_CANDIDATES = ("annotation.vsp", "obsmat.txt", "annotations.txt")
_LABEL = {"eth": "ETH", "ucy": "UCY", "hermes": "HERMES", "sdd": "SDD", "csv": "CSV"}


def resolve_path(path: str | Path) -> Path:
    """A file path as given, or the known annotation file inside a directory.

    Raises:
        DataFormatError: missing path, or a directory without any known annotation file.
    """
    p = Path(path)
    if not p.exists():
        raise missing_file(p)
    if p.is_dir():
        for name in DIR_CANDIDATES:
            if (p / name).is_file():
                return p / name
        raise DataFormatError(f"{p}: directory holds no known annotation file (expected one of "
                              f"{', '.join(DIR_CANDIDATES)})")
    return p


def _first_data_line(p: Path) -> str:
    comments = False
    try:
        with open(p, encoding="utf-8-sig") as fh:
            for _ in range(1000):
                line = fh.readline()
                if not line:
                    break
                if line.strip() and not line.strip().startswith("#"):
                    return line.strip()
                comments |= bool(line.strip())
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"{p}: unknown format: not a text file") from exc
    except OSError as exc:
        raise DataFormatError(f"{p}: cannot read file ({exc.strerror})") from exc
    if comments:
        raise DataFormatError(f"{p}: no data rows (only '#' comments and blank lines), cannot detect the format")
    raise DataFormatError(f"{p}: empty file, cannot detect the format")


def _numeric(tokens: list[str]) -> bool:
    try:
        [float(t) for t in tokens]
    except ValueError:
        return False
    return True


def detect_format(path: str | Path) -> str:
    """The data format of a file (or directory), from its name, then from its first data line.

    ``obsmat.txt`` -> eth; ``*.vsp`` -> ucy; ``*.csv`` -> csv; 10 columns ending in a quoted label
    -> sdd; 5 numeric columns (``ID FRAME X Y Z``) -> hermes; 8 numeric columns -> eth.

    Returns:
        One of ``FORMATS``.
    Raises:
        DataFormatError: missing, empty or unrecognised file (naming it and the first line).
    """
    p = resolve_path(path)
    name = p.name.lower()
    if name == "obsmat.txt":
        return "eth"
    if name.endswith(".vsp"):
        return "ucy"
    if name.endswith(".csv"):
        return "csv"
    first = _first_data_line(p)
    tok = first.split()
    if len(tok) == 10 and tok[-1].startswith('"') and _numeric(tok[:9]):
        return "sdd"
    if len(tok) == 5 and _numeric(tok):
        return "hermes"
    if len(tok) == 8 and _numeric(tok):
        return "eth"
    raise DataFormatError(f"{p}: unknown format (expected obsmat.txt, *.vsp, *.csv, SDD annotations or "
                          f"HERMES 'ID FRAME X Y Z'; first line {first[:60]!r})")


def scene_name(p: Path, fmt: str) -> str:
    """``ETH/seq_eth``, ``UCY/zara01``, ``HERMES/uo-180-180-180``, ``SDD/hyang/video7``, ``CSV/<stem>``."""
    if fmt in ("eth", "ucy"):
        top = p.parent.parent.name
        prefix = top if top.upper() in ("ETH", "UCY") else _LABEL[fmt]
        return f"{prefix}/{p.parent.name}"
    if fmt == "sdd":
        return f"SDD/{p.parent.parent.name}/{p.parent.name}"
    return f"{_LABEL[fmt]}/{p.stem}"


def load_scene(path: str | Path, *, format: str = "auto", homography: str | Path | None = None,
               cfg: DataConfig | None = None) -> Scene:
    """Load trajectories and obstacles of one recording.

    Obstacles: ``map.xml`` beside ETH/UCY files when present, plus a UCY vsp's own line and
    (whole-recording) cylinder obstacles (:func:`~socialfg.data.ucy.vsp_obstacles_m`), the two corridor walls for HERMES (their length
    measured on the training part, :func:`~socialfg.data.split.training_part`)
    (:func:`~socialfg.data.hermes.hermes_walls`), none for SDD and CSV. ``cfg.resample_hz > 0``
    resamples the table (:func:`~socialfg.data.kinematics.resample`); ``cfg.sdd_labels`` picks the
    SDD classes.

    Args:
        path: a file or a directory holding ``annotation.vsp`` / ``obsmat.txt`` / ``annotations.txt``.
        format: one of ``FORMATS`` or ``"auto"`` (:func:`detect_format`).
        homography: UCY only: pixel -> metre matrix file (default ``H.txt`` beside the vsp).
        cfg: data settings; default ``DataConfig()``.
    Returns:
        Scene with name, trajectories, obstacles, resolved path and format.
    Raises:
        DataFormatError: unknown format or any file error of the loaders.
    """
    cfg = cfg if cfg is not None else DataConfig()
    p = resolve_path(path)
    fmt = detect_format(p) if format == "auto" else format
    if fmt not in FORMATS:
        raise DataFormatError(f"{p}: unknown format {format!r} (expected 'auto' or one of {', '.join(FORMATS)})")
    obstacles = Obstacles()
    if fmt == "eth":
        traj = load_eth(p)
    elif fmt == "ucy":
        traj, in_vsp = load_ucy_scene(p, homography=homography)  # its own line / cylinder obstacles too
    elif fmt == "hermes":
        traj = load_hermes(p)
        # the wall length is measured from the data: from its training part only, so nothing of the
        # test part shapes the scene a method is evaluated in
        obstacles = hermes_walls(p, training_part(traj, cfg))
    elif fmt == "sdd":
        traj = load_sdd(p, labels=cfg.sdd_labels)
    else:
        traj = load_csv(p)
    if fmt in ("eth", "ucy") and (p.parent / "map.xml").is_file():
        obstacles = load_map_xml(p.parent / "map.xml")
    if fmt == "ucy" and len(in_vsp.segments):  # students, university recordings
        obstacles = Obstacles(np.concatenate([obstacles.segments, in_vsp.segments]))
    if cfg.resample_hz > 0:
        traj = resample(traj, cfg.resample_hz)
    name = scene_name(p, fmt)
    logger.info("loaded %s (%s): %d rows, %d agents, %g fps, %d wall segments", name, fmt, len(traj),
                len(traj.agents), traj.fps, len(obstacles.segments))
    return Scene(name, traj, obstacles, str(p), fmt)
