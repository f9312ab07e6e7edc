"""Static obstacles: OpenTraj ``map.xml`` wall segments (ETH, UCY), in metres."""
from __future__ import annotations

import logging
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from socialfg.data._table import MAX_ABS_COORD_M, read_text
from socialfg.errors import DataFormatError
from socialfg.types import Obstacles

logger = logging.getLogger(__name__)

_LINE_TAG = re.compile(r"<(?:[\w.-]+:)?Line\b")


def load_map_xml(path: str | Path) -> Obstacles:
    """Read the ``<Line x1=.. y1=.. x2=.. y2=..>`` elements of an OpenTraj ``map.xml``.

    Namespaces are ignored; other elements (``Points``, ``thickness``) are not used.

    Args:
        path: the ``map.xml`` file.
    Returns:
        Obstacles with ``segments`` (S, 2, 2) float64, metres, world frame (S may be 0).
    Raises:
        DataFormatError: missing/empty file, invalid XML (with its line), a ``Line`` lacking a
            coordinate or with a non-numeric / non-finite one or one beyond
            :data:`~socialfg.data._table.MAX_ABS_COORD_M` (with its line).
    """
    p = Path(path)
    text = read_text(p, layout="OpenTraj map.xml with <Line x1 y1 x2 y2> elements")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise DataFormatError(f"{p}: line {line}, column {col}: invalid XML ({exc})") from exc
    # document-order line numbers of the <Line> tags, for messages only
    line_no = [text.count("\n", 0, m.start()) + 1 for m in _LINE_TAG.finditer(text)]
    segs = []
    k = 0
    for el in root.iter():
        if el.tag.rsplit("}", 1)[-1] != "Line":
            continue
        where = f"line {line_no[k]}" if k < len(line_no) else f"Line element {k + 1}"
        vals = []
        for name in ("x1", "y1", "x2", "y2"):
            raw = el.get(name)
            if raw is None:
                raise DataFormatError(f"{p}: {where}, field '{name}': expected a Line attribute, found none")
            try:
                v = float(raw)
            except ValueError as exc:
                raise DataFormatError(f"{p}: {where}, field '{name}': expected a number, found {raw!r}") from exc
            if not np.isfinite(v):
                raise DataFormatError(f"{p}: {where}, field '{name}': expected a finite number, found {raw!r}")
            if abs(v) > MAX_ABS_COORD_M:  # a wall that long is sampled cell by cell by the walkable map
                raise DataFormatError(f"{p}: {where}, field '{name}': expected |coordinate| <= {MAX_ABS_COORD_M:g} m, "
                                      f"found {raw} (an outlier or wrong units)")
            vals.append(v)
        segs.append([[vals[0], vals[1]], [vals[2], vals[3]]])
        k += 1
    logger.debug("%s: %d wall segments", p, len(segs))
    return Obstacles(np.array(segs, dtype=np.float64).reshape(-1, 2, 2))
