"""Atomic file writes: a unique temporary sibling, renamed over the target on success.

A reader never sees a half-written file where a finished one is expected, a failed write leaves no
temporary file behind, and two runs writing the same folder at once never share a temporary name
(each is made by :func:`tempfile.mkstemp`: process- and call-unique).
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a unique temporary sibling of ``path`` to write; rename it over ``path`` on success,
    remove it on any failure. ``suffix`` keeps an extension some writers insist on (``.npz``, an
    animation's container). The file is world-readable (0644), as outputs are for sharing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
