r"""Levenberg–Marquardt driven from Python, and marginal covariances.

Why not ``gtsam.LevenbergMarquardtOptimizer``: with custom Python factors, gtsam's C++ optimizers
copy all ``Values`` for every Python callback, so one iteration costs O(factors x variables), i.e.
quadratic in graph size (issue 4). Here each iteration calls ``graph.linearize(values)`` once
(each custom factor's callback runs once, reading the shared ``Values``) and does the rest on the
linear system in C++:

1. linearise: :math:`\|A\delta - b\|^2` (robust factors come reweighted, as in gtsam);
2. damp: add, for every variable :math:`j` of dimension :math:`d_j`, the prior
   :math:`\lambda \|\delta_j\|^2` as ``JacobianFactor(j, I, 0, Isotropic.Sigma(d_j, 1/sqrt(lambda)))``;
3. solve the damped normal equations :math:`(A^\top A + \lambda I)\delta = A^\top b` by multifrontal
   elimination with one COLAMD ordering, computed once (damping adds unary factors only, so the
   sparsity pattern, hence the ordering, never changes);
4. retract :math:`x \oplus \delta`; accept if the nonlinear error decreases (:math:`\lambda /= 10`),
   else :math:`\lambda *= 10` and solve again.

Choice: identity damping (Levenberg), gtsam's default (``diagonalDamping = false``), rather than
Marquardt's :math:`\lambda\,\mathrm{diag}(A^\top A)`: the variables are all metres or m/s of
similar scale, and gtsam's Python wrapper exposes no cheap Hessian diagonal.
"""
from __future__ import annotations

import logging
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass

import gtsam
import numpy as np
from numpy.typing import NDArray

from socialfg.errors import ConvergenceError, InputError
from socialfg.graph.config import GraphConfig
from socialfg.graph.keys import format_key

logger = logging.getLogger(__name__)

LAMBDA_FACTOR = 10.0
LAMBDA_MIN = 1e-12  # keeps lambda / 10 from underflowing to a singular solve
ABSOLUTE_DECREASE_TOL = 1e-12  # gtsam's absoluteErrorTol: below this a decrease is rounding noise
LAMBDA_MAX = 1e5  # gtsam's lambdaUpperBound: beyond it the step is ~ gradient / lambda, nothing left to gain


@dataclass(frozen=True)
class LmResult:
    """Outcome of :func:`levenberg_marquardt`.

    Attributes:
        values: the optimised variables (a new ``gtsam.Values``; the initial one is untouched).
        error: the graph's nonlinear error at ``values``, :math:`\\sum_f \\rho_f(\\cdot)`
            (``graph.error``), dimensionless.
        iterations: outer iterations run (linearisations), at most ``cfg.lm_max_iter``.
        converged: a stopping test held before ``lm_max_iter``: relative error decrease below
            ``cfg.lm_tol``, absolute decrease below ``ABSOLUTE_DECREASE_TOL`` (a zero-residual
            problem at rounding level), zero error, or no step decreased the error even at the
            largest damping ``LAMBDA_MAX`` (a minimum to numerical precision).
    """

    values: gtsam.Values
    error: float
    iterations: int
    converged: bool


def _check_keys(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, what: str) -> list[int]:
    keys = list(graph.keyVector())
    missing = [k for k in keys if not values.exists(k)]
    if missing:
        names = ", ".join(format_key(k) for k in missing[:5])
        raise InputError(f"{what}: {len(missing)} graph variables have no initial value, e.g. {names}")
    return keys


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    # gtsam's indeterminate-system message is a paragraph; its first sentence names the variable
    m = re.match(r"(.*?near variable \S+(?: \(Symbol: [^)]*\))?)", text)
    return m.group(1) if m else text[:200]


class _Damping:
    """Damping factors per lambda, built once per lambda value and reused across retries."""

    def __init__(self, dims: dict[int, int]) -> None:
        self._dims = dims
        self._eye = {d: np.eye(d) for d in set(dims.values())}
        self._zero = {d: np.zeros(d) for d in set(dims.values())}
        self._cache: dict[float, gtsam.GaussianFactorGraph] = {}

    def graph(self, lam: float) -> gtsam.GaussianFactorGraph:
        gfg = self._cache.get(lam)
        if gfg is None:
            sigma = 1.0 / math.sqrt(lam)
            models = {d: gtsam.noiseModel.Isotropic.Sigma(d, sigma) for d in self._eye}
            gfg = gtsam.GaussianFactorGraph()
            for key, d in self._dims.items():
                gfg.push_back(gtsam.JacobianFactor(key, self._eye[d], self._zero[d], models[d]))
            self._cache[lam] = gfg
        return gfg


def levenberg_marquardt(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    *,
    cfg: GraphConfig,
    ordering: gtsam.Ordering | None = None,
) -> LmResult:
    """Minimise ``graph.error`` from ``initial`` by Levenberg–Marquardt (see the module docstring).

    Args:
        graph: the nonlinear factor graph; built-in and custom factors alike.
        initial: a value for every variable of ``graph`` (extra variables are carried unchanged).
        cfg: ``lm_max_iter``, ``lm_lambda0``, ``lm_tol`` are used.
        ordering: elimination ordering of the graph's variables; default COLAMD, computed once.
            Pass one to reuse it across hypotheses with the same structure.
    Returns:
        :class:`LmResult`. Running out of iterations is not an error: ``converged`` is False and
        a warning is logged.
    Raises:
        InputError: a graph variable has no initial value.
        ConvergenceError: the initial error is not finite, or the linear solve fails.
    """
    keys = _check_keys(graph, initial, "levenberg_marquardt")
    values = initial
    error = graph.error(values)
    if not math.isfinite(error):
        raise ConvergenceError(f"levenberg_marquardt: initial error is {error} (non-finite residual or Jacobian)")
    if not keys or error == 0.0:
        return LmResult(values=gtsam.Values(values), error=error, iterations=0, converged=True)
    if ordering is None:
        ordering = graph.orderingCOLAMD()
    all_dims = initial.dims()
    damping = _Damping({k: all_dims[k] for k in keys})

    lam = min(cfg.lm_lambda0, LAMBDA_MAX)
    converged = False
    iteration = 0
    while iteration < cfg.lm_max_iter:
        iteration += 1
        linear = graph.linearize(values)
        accepted = False
        while lam <= LAMBDA_MAX:
            damped = gtsam.GaussianFactorGraph()
            damped.push_back(linear)
            damped.push_back(damping.graph(lam))
            try:
                delta = damped.optimize(ordering)
            except RuntimeError as exc:
                raise ConvergenceError(
                    f"levenberg_marquardt: linear solve failed at iteration {iteration} "
                    f"(lambda={lam:g}): {_one_line(exc)}"
                ) from exc
            trial = values.retract(delta)
            trial_error = graph.error(trial)
            if math.isfinite(trial_error) and trial_error < error:
                accepted = True
                break
            lam *= LAMBDA_FACTOR
        if not accepted:
            logger.debug("LM: no step decreases the error %.6g up to lambda %g; stopping", error, LAMBDA_MAX)
            converged = True
            break
        decrease = error - trial_error
        relative = decrease / error
        values, error = trial, trial_error
        lam = max(lam / LAMBDA_FACTOR, LAMBDA_MIN)
        logger.debug("LM iteration %d: error %.9g, lambda %g", iteration, error, lam)
        if error == 0.0 or relative < cfg.lm_tol or decrease < ABSOLUTE_DECREASE_TOL:
            converged = True
            break
    if not converged:
        logger.debug("LM: no convergence in %d iterations (error %.6g)", cfg.lm_max_iter, error)
    return LmResult(values=values, error=error, iterations=iteration, converged=converged)


def marginal_covariances(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    keys: Iterable[int],
) -> dict[int, NDArray[np.float64]]:
    """Marginal covariance of each variable in ``keys``, from the graph linearised at ``values``.

    Uses ``gtsam.Marginals`` (Cholesky): one multifrontal elimination of the whole graph, about the
    cost of one LM iteration, then per key a Bayes-tree query that is cheap near the root and up to
    O(depth) dense clique work for variables deep in the tree; ask only for the keys you need
    (the virtual agents), after the optimum.

    Args:
        graph, values: the graph and its (optimised) variables.
        keys: gtsam keys, e.g. from :func:`~socialfg.graph.keys.u_key`.
    Returns:
        ``{key: (d, d) float64}`` in the variable's tangent space (Point2: m^2, world frame).
    Raises:
        InputError: a key that is not a variable of ``values``.
        ConvergenceError: the linearised system is singular (an unconstrained variable).
    """
    _check_keys(graph, values, "marginal_covariances")
    keys = list(keys)
    absent = [k for k in keys if not values.exists(k)]
    if absent:
        raise InputError(f"marginal_covariances: {format_key(absent[0])} is not a variable of the graph")
    try:
        marginals = gtsam.Marginals(graph, values)
        return {k: np.array(marginals.marginalCovariance(k), dtype=np.float64) for k in keys}
    except RuntimeError as exc:
        raise ConvergenceError(
            f"marginal_covariances: singular system, is a variable unconstrained? {_one_line(exc)}"
        ) from exc
