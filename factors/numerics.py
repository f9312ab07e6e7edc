"""Central differences for checking the analytic Jacobians of the custom factors.

Follows gtsam's ``utils/numerical_derivative.py`` (central differences), restricted to vector
spaces: every variable of our custom factors is a ``Point2`` (positions, velocities), so
``retract(x, d) = x + d`` and the plain Euclidean difference is the right derivative.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

DEFAULT_STEP = 1e-6  # metres or m/s; central differences are O(h^2), round-off O(eps / h)


def central_difference(f: Callable[[NDArray], NDArray], x: NDArray, *, h: float = DEFAULT_STEP
                       ) -> NDArray:
    r"""Jacobian of ``f`` at ``x`` by central differences, :math:`(f(x + h e_k) - f(x - h e_k)) / 2h`.

    Args:
        f: maps an (n,) float64 vector to an (m,) (or scalar) float64 vector.
        x: (n,) float64 point.
        h: step size, in the unit of ``x``.
    Returns:
        (m, n) float64 Jacobian.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    cols = []
    for k in range(x.size):
        step = np.zeros_like(x)
        step[k] = h
        hi = np.atleast_1d(np.asarray(f(x + step), dtype=np.float64)).reshape(-1)
        lo = np.atleast_1d(np.asarray(f(x - step), dtype=np.float64)).reshape(-1)
        cols.append((hi - lo) / (2.0 * h))
    return np.stack(cols, axis=1)


def central_difference_args(f: Callable[..., NDArray], args: tuple[NDArray, ...], index: int, *,
                            h: float = DEFAULT_STEP) -> NDArray:
    """Jacobian of ``f(*args)`` with respect to ``args[index]`` by central differences.

    Args:
        f: function of several (2,) arrays returning an (m,) array.
        args: the point; ``args[index]`` is perturbed.
        index: which argument.
        h: step size.
    Returns:
        (m, len(args[index])) float64 Jacobian.
    """
    def g(x: NDArray) -> NDArray:
        a = list(args)
        a[index] = x
        return f(*a)

    return central_difference(g, np.asarray(args[index], dtype=np.float64), h=h)
