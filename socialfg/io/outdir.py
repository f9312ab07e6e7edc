"""The output folder of a run (``--out``): checked before any computing, held by one run at a time,
and cleaned of what this run replaces.

- :func:`prepare_out`: ``--out`` that is an existing file, or a folder that cannot be created or
  written, is a one-line :class:`InputError` at once, not after minutes of computing.
- :class:`OutputLock`: an advisory ``fcntl`` lock on ``OUT/.socialfg.lock`` for the whole run. A
  second run on the same folder refuses at once with a clear line; the operating system drops the
  lock when its holder ends in any way (SIGKILL included), so a killed run never blocks a rerun.
- :func:`remove_stale`: the files a previous run wrote that this run replaces but does not write
  (``report.png`` after ``--no-figures``, the track file of a robot no longer evaluated).
"""
from __future__ import annotations

import os
from pathlib import Path

from socialfg.errors import InputError

LOCK_NAME = ".socialfg.lock"


def prepare_out(out: str | Path, *, option: str = "--out") -> Path:
    """Create ``out`` (a folder) if needed and check that it can be written; returns it."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {out}: is an existing file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {out}: cannot create the folder ({exc.strerror})") from exc
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"{option} {out}: the folder is not writable")
    return out


class OutputLock:
    """Hold ``OUT/.socialfg.lock`` while a run writes ``OUT`` (a context manager).

    Raises:
        InputError: another process holds the lock (its pid is in the message).
    """

    def __init__(self, out: str | Path, *, option: str = "--out") -> None:
        self.path = Path(out) / LOCK_NAME
        self.option = option
        self._fd: int | None = None

    def __enter__(self) -> OutputLock:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock (documented in the README)
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise InputError(f"{self.option} {self.path.parent}: another socialfg run (pid {holder}) is writing "
                             f"there; wait for it to finish or choose another folder") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def remove_stale(candidates: list[Path], written: list[Path]) -> list[Path]:
    """Remove each file of ``candidates`` that exists and this run did not write; returns them."""
    keep = {Path(p).resolve() for p in written}
    removed = []
    for p in candidates:
        p = Path(p)
        if p.is_file() and p.resolve() not in keep:
            p.unlink()
            removed.append(p)
    return removed
