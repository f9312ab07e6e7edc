"""GTSAM keys of the socialfg graph: the only module that builds them.

Each variable is a :mod:`gtsam.symbol_shorthand` symbol whose letter says what it is and whose
index packs the agent and the window slot:

- ``x_key(agent, k)``: position (Point2, metres, world frame) of tracked agent ``agent`` at slot ``k``;
- ``v_key(agent, k)``: its velocity (Point2, m/s, world frame);
- ``u_key(virtual, k)``: position of imputed (virtual) person ``virtual`` at slot ``k``.

Packing: ``index = agent * 1000 + k``. Limits: ``0 <= k < 1000`` (window slots; 1000 frames is
far beyond a 1 s window at any LiDAR rate) and ``0 <= agent < 10**12`` (so the index stays
below ``10**15 < 2**56``, the index bits of a gtsam ``Symbol``). Anything beyond raises
:class:`~socialfg.errors.InputError`, never a silently colliding key.
"""
from __future__ import annotations

import operator

import gtsam
import numpy as np
from gtsam.symbol_shorthand import U, V, X

from socialfg.errors import InputError

SLOTS_PER_AGENT = 1000
MAX_AGENT = 10**12
_LETTERS = {"x": X, "v": V, "u": U}
_ROLES = {"x": "position", "v": "velocity", "u": "virtual position"}


def _index(agent: int, k: int, what: str) -> int:
    try:
        a = operator.index(agent)
        s = operator.index(k)
    except TypeError as exc:
        raise InputError(f"{what}: agent and slot must be integers, found {agent!r}, {k!r}") from exc
    if not 0 <= a < MAX_AGENT:
        raise InputError(f"{what}: agent id must be in [0, {MAX_AGENT}), found {a}")
    if not 0 <= s < SLOTS_PER_AGENT:
        raise InputError(f"{what}: window slot must be in [0, {SLOTS_PER_AGENT}), found {s}")
    return a * SLOTS_PER_AGENT + s


def x_key(agent: int, k: int) -> int:
    """Key of tracked agent ``agent``'s position at window slot ``k``."""
    return X(_index(agent, k, "x_key"))


def v_key(agent: int, k: int) -> int:
    """Key of tracked agent ``agent``'s velocity at window slot ``k``."""
    return V(_index(agent, k, "v_key"))


def u_key(virtual: int, k: int) -> int:
    """Key of virtual (imputed) person ``virtual``'s position at window slot ``k``."""
    return U(_index(virtual, k, "u_key"))


def unpack_key(key: int) -> tuple[str, int, int]:
    """Inverse of the key builders: ``(letter, agent, k)``, letter in ``{"x", "v", "u"}``.

    Raises:
        InputError: a key not built by this module.
    """
    sym = gtsam.Symbol(operator.index(key))
    letter = chr(sym.chr())
    if letter not in _LETTERS:
        raise InputError(f"unpack_key: key {key} ({gtsam.DefaultKeyFormatter(key)}) is not an x/v/u key")
    agent, k = divmod(sym.index(), SLOTS_PER_AGENT)
    return letter, agent, k


def format_key(key: int) -> str:
    """A readable name for debug output, e.g. ``x[agent=3,k=7]``; other keys as gtsam prints them.

    Usable as a gtsam ``keyFormatter`` (``graph.print("", format_key)``).
    """
    try:
        letter, agent, k = unpack_key(key)
    except InputError:
        return gtsam.DefaultKeyFormatter(key)
    return f"{letter}[agent={agent},k={k}]"


def keys_array(letter: str, agent, k) -> np.ndarray:
    """Vectorised :func:`x_key` / :func:`v_key` / :func:`u_key`: (m,) int64 keys of ``letter`` for
    (m,) agents and slots (a gtsam ``Symbol`` is ``ord(letter) << 56 | index``).

    Raises:
        InputError: a letter other than x, v, u, or an agent or slot out of range.
    """
    if letter not in _LETTERS:
        raise InputError(f"keys_array: letter must be one of x, v, u, found {letter!r}")
    a = np.asarray(agent, dtype=np.int64)
    s = np.asarray(k, dtype=np.int64)
    if a.size and (a.min() < 0 or a.max() >= MAX_AGENT or s.min() < 0 or s.max() >= SLOTS_PER_AGENT):
        raise InputError(f"keys_array: agent ids must be in [0, {MAX_AGENT}) and slots in [0, {SLOTS_PER_AGENT})")
    return (np.int64(ord(letter)) << np.int64(56)) | (a * SLOTS_PER_AGENT + s)
