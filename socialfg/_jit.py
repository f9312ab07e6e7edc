"""numba's ``njit`` when numba is installed, else a no-op decorator (the numpy paths then run)."""
from __future__ import annotations

try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency; the numpy paths are the fallback
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        def wrap(fn):
            return fn
        return wrap

__all__ = ["HAVE_NUMBA", "njit"]
