r"""Levenberg–Marquardt on a :class:`~socialfg.graph.problem.Problem`: linearised in numpy, solved
by one Cholesky (dense for small graphs, sparse beyond).

The algorithm is :func:`socialfg.graph.solve.levenberg_marquardt` step for step (same damping,
same acceptance and stopping rules, same constants), so the two paths give the same optimum to
floating-point tolerance; only the cost differs. Per iteration:

1. every factor set linearises all its factors at once (:meth:`FactorSet.linearize`);
2. the normal equations :math:`H = \sum J^\top J`, :math:`g = \sum J^\top r` are summed from the
   2x2 blocks in one ``bincount`` (dense) or one COO matrix (sparse);
3. :math:`(H + \lambda I)\,\delta = -g` by Cholesky, :math:`x \oplus \delta = x + \delta` (all
   variables are ``Point2``), accepted when the error decreases.

Choice: dense below :data:`DENSE_MAX_UNKNOWNS` unknowns (a hypothesis graph has a few dozen; a
dense factorisation there costs microseconds), scipy's sparse LU beyond (the tracker's window: a
chain per track, a few ties at the last slot), with a minimum-degree ordering of :math:`H + H^\top` (the matrix is symmetric).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import gtsam
import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg
from numpy.typing import NDArray

from socialfg.config import GraphConfig
from socialfg.errors import ConvergenceError
from socialfg.graph.chain import HAVE_NUMBA
from socialfg.graph.problem import Problem, merge_problems
from socialfg.graph.solve import (ABSOLUTE_DECREASE_TOL, LAMBDA_FACTOR, LAMBDA_MAX, LAMBDA_MIN, levenberg_marquardt,
                                  marginal_covariances)

logger = logging.getLogger(__name__)

DENSE_MAX_UNKNOWNS = 400


@dataclass(frozen=True)
class BatchedResult:
    """Outcome of :func:`batched_levenberg_marquardt` (fields as :class:`~socialfg.graph.solve.LmResult`,
    with the values as an (n, 2) array in the problem's variable order)."""

    x: NDArray
    error: float
    iterations: int
    converged: bool


def _block_products(lins) -> tuple[NDArray, NDArray]:
    """Every factor's :math:`J^\\top J` block and :math:`J^\\top r`, flattened in the order the
    normal-equation patterns index them: ((sum m (2k)^2,), (sum m 2k,))."""
    vals, gv = [], []
    for lin in lins:
        m, _, k, _ = lin.jac.shape
        j = lin.jac.reshape(m, -1, 2 * k)
        vals.append(np.matmul(j.transpose(0, 2, 1), j).ravel())
        gv.append(np.matmul(lin.res[:, None, :], j).ravel())
    return np.concatenate(vals), np.concatenate(gv)


class NormalEquations:
    """:math:`H = J^\top J` and :math:`g = J^\top r` of a problem, with the sparsity pattern built
    once: every linearisation of a set has the same variables, so the position of each 2x2 block
    in ``H`` is fixed and one ``bincount`` per iteration sums the blocks into place.

    Args:
        problem: the graph.
        dense: ``H`` as a dense ndarray (small graphs) or scipy CSC.
        chain: solve a tracker window (``problem.chain``) with :mod:`socialfg.graph.chain`.
    """

    def __init__(self, problem: Problem, *, dense: bool, chain: bool = True) -> None:
        self.problem, self.dense = problem, dense
        # a tracker window (problem.chain) is handed to the chain solver as COO triplets, summed there
        self.triplets = chain and not dense and problem.chain is not None and HAVE_NUMBA
        self.n2 = 2 * problem.n
        self._pattern: tuple | None = None

    def _build_pattern(self, lins) -> tuple:
        n2 = self.n2
        rows, cols, gidx = [], [], []
        for lin in lins:
            m, _, k, _ = lin.jac.shape
            idx = (2 * lin.var[:, :, None] + np.arange(2)).reshape(m, 2 * k)
            rows.append(np.broadcast_to(idx[:, :, None], (m, 2 * k, 2 * k)).ravel())
            cols.append(np.broadcast_to(idx[:, None, :], (m, 2 * k, 2 * k)).ravel())
            gidx.append(idx.ravel())
        diag = np.arange(n2)  # the whole diagonal is in the pattern, so damping has a slot everywhere
        r, c = np.concatenate(rows + [diag]), np.concatenate(cols + [diag])
        if self.triplets:
            return (r.astype(np.int64), c.astype(np.int64)), np.concatenate(gidx), None
        if self.dense:
            return r * n2 + c, np.concatenate(gidx), None
        key = c * n2 + r  # CSC order: by column, then row
        uniq, pos = np.unique(key, return_inverse=True)
        indices = (uniq % n2).astype(np.int32)
        indptr = np.searchsorted(uniq // n2, np.arange(n2 + 1)).astype(np.int32)
        diag_pos = np.searchsorted(uniq, diag * n2 + diag)
        return pos, np.concatenate(gidx), (len(uniq), indices, indptr, diag_pos)

    def __call__(self, x: NDArray):
        """(H, g) at ``x``; H as ``(rows, cols, vals)`` COO triplets when :attr:`triplets` is set."""
        lins = [f.linearize(x) for f in self.problem.factors]
        if self._pattern is None:
            self._pattern = self._build_pattern(lins)
        pos, gidx, csc = self._pattern
        vals, gv = _block_products(lins)
        v = np.concatenate([vals, np.zeros(self.n2)])  # the diagonal's slots (damping) close the pattern
        g = np.bincount(gidx, weights=gv, minlength=self.n2)
        if self.triplets:
            return (pos[0], pos[1], v), g
        if self.dense:
            return np.bincount(pos, weights=v, minlength=self.n2 * self.n2).reshape(self.n2, self.n2), g
        nnz, indices, indptr, _ = csc
        data = np.bincount(pos, weights=v, minlength=nnz)
        return scipy.sparse.csc_matrix((data, indices, indptr), shape=(self.n2, self.n2)), g

    def solve(self, h, g: NDArray, lam: float) -> NDArray:
        r""":math:`\delta = -(H + \lambda I)^{-1} g`."""
        if self.triplets:
            return self.problem.chain.solve(*h, g, lam)
        if self.dense:
            a = h.copy()
            a[np.diag_indices_from(a)] += lam
            return scipy.linalg.cho_solve(scipy.linalg.cho_factor(a, lower=True, check_finite=False), -g,
                                          check_finite=False)
        data = h.data.copy()
        data[self._pattern[2][3]] += lam
        a = scipy.sparse.csc_matrix((data, h.indices, h.indptr), shape=h.shape)
        return scipy.sparse.linalg.splu(a, permc_spec="MMD_AT_PLUS_A").solve(-g)


def normal_equations(problem: Problem, x: NDArray, *, dense: bool):
    """:math:`H = J^\top J` ((2n, 2n), dense ndarray or scipy CSC) and :math:`g = J^\top r` ((2n,))
    of the whole problem linearised at ``x`` (:class:`NormalEquations`, once)."""
    return NormalEquations(problem, dense=dense)(x)


def batched_levenberg_marquardt(problem: Problem, *, cfg: GraphConfig, x0: NDArray | None = None) -> BatchedResult:
    """Minimise the problem's error from ``x0`` (default ``problem.x0``); see the module docstring.

    Args:
        problem: the graph as arrays.
        cfg: ``lm_max_iter``, ``lm_lambda0``, ``lm_tol``.
        x0: (n, 2) start, default the problem's initial values.
    Returns:
        :class:`BatchedResult`; running out of iterations is not an error (``converged`` False).
    Raises:
        ConvergenceError: the initial error is not finite, or the damped system is singular.
    """
    x = np.array(problem.x0 if x0 is None else x0, dtype=np.float64)
    error = problem.error(x)
    if not math.isfinite(error):
        raise ConvergenceError(f"levenberg_marquardt: initial error is {error} (non-finite residual or Jacobian)")
    used = problem.used()
    if not used.any() or error == 0.0:
        return BatchedResult(x, error, 0, True)
    system = NormalEquations(problem, dense=2 * problem.n <= DENSE_MAX_UNKNOWNS)
    lam = min(cfg.lm_lambda0, LAMBDA_MAX)
    converged = False
    iteration = 0
    while iteration < cfg.lm_max_iter:
        iteration += 1
        h, g = system(x)
        accepted = False
        while lam <= LAMBDA_MAX:
            try:
                delta = system.solve(h, g, lam)
            except (np.linalg.LinAlgError, RuntimeError, ValueError, ZeroDivisionError) as exc:
                raise ConvergenceError(f"levenberg_marquardt: linear solve failed at iteration {iteration} "
                                       f"(lambda={lam:g}): {exc}") from exc
            trial = x + delta.reshape(-1, 2)
            trial_error = problem.error(trial)
            if math.isfinite(trial_error) and trial_error < error:
                accepted = True
                break
            lam *= LAMBDA_FACTOR
        if not accepted:
            converged = True
            break
        decrease = error - trial_error
        relative = decrease / error
        x, error = trial, trial_error
        lam = max(lam / LAMBDA_FACTOR, LAMBDA_MIN)
        if error == 0.0 or relative < cfg.lm_tol or decrease < ABSOLUTE_DECREASE_TOL:
            converged = True
            break
    return BatchedResult(x, error, iteration, converged)


def covariance_of(h: NDArray) -> NDArray:
    """H^{-1} of an information matrix, or ``LinAlgError`` where H is numerically singular.

    Singular means a reciprocal 1-norm condition number at or below n * eps (LAPACK's rule, as
    ``numpy.linalg.matrix_rank``): a rank-deficient H inverts, through rounding, to a huge finite
    matrix that can even pass a Cholesky test, depending on the BLAS build and the CPU.
    """
    cov = np.linalg.inv(h)
    if not np.all(np.isfinite(cov)):
        raise np.linalg.LinAlgError("non-finite inverse")
    if np.linalg.norm(h, 1) * np.linalg.norm(cov, 1) * len(h) * np.finfo(np.float64).eps >= 1.0:
        raise np.linalg.LinAlgError("singular to working precision")
    np.linalg.cholesky(0.5 * (cov + cov.T))
    return cov


def batched_marginals(problem: Problem, x: NDArray, var: NDArray) -> NDArray:
    """(len(var), 2, 2) marginal covariances of variables ``var`` from the problem linearised at
    ``x`` (the blocks of :math:`H^{-1}`, as ``gtsam.Marginals``).

    Raises:
        ConvergenceError: the linearised system is singular (an unconstrained variable).
    """
    used = problem.used()
    h, _ = normal_equations(problem, x, dense=True)
    keep = np.repeat(used, 2)
    try:
        cov = covariance_of(h[np.ix_(keep, keep)])
    except np.linalg.LinAlgError as exc:
        raise ConvergenceError(f"marginal_covariances: singular system, is a variable unconstrained? {exc}") from exc
    pos = np.cumsum(used) - 1  # variable index -> index among the used ones
    idx = (2 * pos[np.asarray(var)][:, None] + np.arange(2))
    return cov[idx[:, :, None], idx[:, None, :]]


def solve_problem(problem: Problem, *, cfg: GraphConfig) -> BatchedResult:
    """Solve a problem on the configured path: ``graph.backend = "batched"`` (numpy, this module)
    or ``"gtsam"`` (the reference: GTSAM factors, ``CustomFactor`` s and
    :func:`~socialfg.graph.solve.levenberg_marquardt`). Both give the same optimum to
    floating-point tolerance (tests/graph/test_batched.py)."""
    if cfg.backend == "gtsam":
        graph, values = problem.to_gtsam()
        res = levenberg_marquardt(graph, values, cfg=cfg)
        return BatchedResult(problem.values_array(res.values), res.error, res.iterations, res.converged)
    return batched_levenberg_marquardt(problem, cfg=cfg)


def problem_marginals(problem: Problem, x: NDArray, var: NDArray, *, cfg: GraphConfig) -> NDArray:
    """(len(var), 2, 2) marginal covariances on the configured path (as :func:`solve_problem`)."""
    if cfg.backend == "gtsam":
        graph, _ = problem.to_gtsam()
        values = gtsam.Values()
        for k, p in zip(problem.keys.tolist(), x):
            values.insert(int(k), gtsam.Point2(*p))
        keys = [int(k) for k in problem.keys[np.asarray(var)]]
        cm = marginal_covariances(graph, values, keys)
        return np.stack([cm[k] for k in keys]) if keys else np.zeros((0, 2, 2))
    return batched_marginals(problem, x, var)


class BlockNormalEquations:
    """The normal equations of a merged problem (:func:`~socialfg.graph.problem.merge_problems`) as
    one dense (2 n_g, 2 n_g) block per sub-problem, padded to the largest: a (G, N, N) stack.
    Padding unknowns get 1 on the diagonal and 0 elsewhere, so their step is 0."""

    def __init__(self, merged: Problem, offsets: NDArray, owner: NDArray) -> None:
        self.problem, self.offsets, self.owner = merged, offsets, owner
        self.g_count = len(offsets) - 1
        sizes = np.diff(offsets)
        self.size = int(2 * sizes.max()) if len(sizes) else 0
        local = np.arange(2 * merged.n) - 2 * np.repeat(offsets[:-1], sizes * 2)  # unknown -> index in its block
        self._local, self._ublock = local, np.repeat(np.arange(self.g_count), sizes * 2)
        pad = np.ones((self.g_count, self.size), dtype=bool)
        pad[self._ublock, local] = False
        self.pad = pad
        self._pattern: tuple | None = None

    def errors(self, x: NDArray) -> NDArray:
        """(G,) each sub-problem's error at ``x``."""
        out = np.zeros(self.g_count)
        for f in self.problem.factors:
            out += np.bincount(self.owner[f.owner()], weights=f.errors(x), minlength=self.g_count)
        return out

    def __call__(self, x: NDArray) -> tuple[NDArray, NDArray]:
        """(G, N, N) H blocks and (G, N) gradients at ``x``."""
        lins = [f.linearize(x) for f in self.problem.factors]
        n, gc = self.size, self.g_count
        if self._pattern is None:
            hpos, gpos = [], []
            for lin in lins:
                m, _, k, _ = lin.jac.shape
                unk = (2 * lin.var[:, :, None] + np.arange(2)).reshape(m, 2 * k)
                blk, loc = self._ublock[unk[:, 0]], self._local[unk]
                hpos.append((blk[:, None, None] * n * n + loc[:, :, None] * n + loc[:, None, :]).ravel())
                gpos.append((blk[:, None] * n + loc).ravel())
            self._pattern = (np.concatenate(hpos), np.concatenate(gpos))
        hpos, gpos = self._pattern
        vals, gv = _block_products(lins)
        h = np.bincount(hpos, weights=vals, minlength=gc * n * n).reshape(gc, n, n)
        g = np.bincount(gpos, weights=gv, minlength=gc * n).reshape(gc, n)
        return h, g

    def solve(self, h: NDArray, g: NDArray, lam: NDArray, which: NDArray) -> NDArray:
        """(len(which), N) steps of the sub-problems ``which`` with damping ``lam[which]``."""
        a = h[which].copy()
        d = np.einsum("gii->gi", a)
        d += np.where(self.pad[which], 1.0, lam[which, None])
        return np.linalg.solve(a, -g[which][:, :, None])[:, :, 0]

    def step(self, delta: NDArray, which: NDArray) -> NDArray:
        """(n, 2) the merged variables' step with ``delta`` for sub-problems ``which``, 0 elsewhere."""
        full = np.zeros((self.g_count, self.size))
        full[which] = delta
        return full[self._ublock, self._local].reshape(-1, 2)


def levenberg_marquardt_many(problems: list[Problem], *, cfg: GraphConfig) -> list[BatchedResult]:
    """:func:`batched_levenberg_marquardt` on independent problems at once (the H hypotheses of a
    frame): every sub-problem keeps its own damping, acceptance and stopping, so each result is
    the one its problem alone gives (tests/graph/test_batched.py), while the linearisation, the
    errors and the solves are one numpy pass over all of them.

    Raises:
        ConvergenceError: a problem's initial error is not finite, or a damped system is singular.
    """
    if not problems:
        return []
    merged, offsets, owner = merge_problems(problems)
    system = BlockNormalEquations(merged, offsets, owner)
    gc = len(problems)
    x = merged.x0.copy()
    err = system.errors(x)
    if not np.all(np.isfinite(err)):
        bad = int(np.flatnonzero(~np.isfinite(err))[0])
        raise ConvergenceError(f"levenberg_marquardt: initial error of problem {bad} is {err[bad]} "
                               "(non-finite residual or Jacobian)")
    used = np.bincount(owner[merged.used()], minlength=gc) > 0
    lam = np.full(gc, min(cfg.lm_lambda0, LAMBDA_MAX))
    iters = np.zeros(gc, dtype=np.int64)
    converged = ~used | (err == 0.0)
    active = ~converged.copy()
    while active.any():
        iters[active] += 1
        h, g = system(x)
        pending, accepted = active.copy(), np.zeros(gc, dtype=bool)
        trial_err = err.copy()
        x_new = x.copy()
        while pending.any():
            which = np.flatnonzero(pending)
            try:
                delta = system.solve(h, g, lam, which)
            except np.linalg.LinAlgError as exc:
                raise ConvergenceError(f"levenberg_marquardt: linear solve failed: {exc}") from exc
            trial = x + system.step(delta, which)
            e = system.errors(trial)
            ok = pending & np.isfinite(e) & (e < err)
            if ok.any():
                mask = ok[owner]
                x_new[mask] = trial[mask]
                trial_err[ok] = e[ok]
                accepted |= ok
            fail = pending & ~ok
            lam[fail] *= LAMBDA_FACTOR
            pending = fail & (lam <= LAMBDA_MAX)
        stuck = active & ~accepted  # no step decreased the error up to LAMBDA_MAX: a minimum
        converged |= stuck
        decrease = err - trial_err
        with np.errstate(divide="ignore", invalid="ignore"):
            relative = np.where(err > 0, decrease / err, 0.0)
        x, err = x_new, np.where(accepted, trial_err, err)
        lam[accepted] = np.maximum(lam[accepted] / LAMBDA_FACTOR, LAMBDA_MIN)
        done = accepted & ((err == 0.0) | (relative < cfg.lm_tol) | (decrease < ABSOLUTE_DECREASE_TOL))
        converged |= done
        active = active & ~stuck & ~done & (iters < cfg.lm_max_iter)
    return [BatchedResult(x[offsets[i]:offsets[i + 1]], float(err[i]), int(iters[i]), bool(converged[i]))
            for i in range(gc)]


def marginals_many(problems: list[Problem], results: list[BatchedResult], variables: list[NDArray]
                   ) -> list[NDArray | None]:
    """:func:`batched_marginals` of several problems at their optima, one stacked inversion; None
    for a problem whose system is singular."""
    if not problems:
        return []
    merged, offsets, owner = merge_problems(problems)
    system = BlockNormalEquations(merged, offsets, owner)
    h, _ = system(np.concatenate([r.x for r in results]))
    d = np.einsum("gii->gi", h)
    d += np.where(system.pad, 1.0, 0.0)
    out: list[NDArray | None] = []
    used = merged.used()
    for i, var in enumerate(variables):
        n_i = 2 * int(offsets[i + 1] - offsets[i])
        keep = np.repeat(used[offsets[i]:offsets[i + 1]], 2)
        try:
            cov = covariance_of(h[i, :n_i, :n_i][np.ix_(keep, keep)])
        except np.linalg.LinAlgError:
            out.append(None)
            continue
        pos = np.cumsum(keep[::2]) - 1
        idx = 2 * pos[np.asarray(var)][:, None] + np.arange(2)
        out.append(cov[idx[:, :, None], idx[:, None, :]])
    return out


def solve_many(problems: list[Problem], *, cfg: GraphConfig) -> list[BatchedResult]:
    """:func:`solve_problem` of independent problems: in lockstep on the batched path
    (:func:`levenberg_marquardt_many`), one by one on the reference path."""
    if cfg.backend == "gtsam":
        return [solve_problem(p, cfg=cfg) for p in problems]
    return levenberg_marquardt_many(problems, cfg=cfg)


def marginals_of(problems: list[Problem], results: list[BatchedResult], variables: list[NDArray], *,
                 cfg: GraphConfig) -> list[NDArray | None]:
    """Marginal covariances of ``variables[i]`` in ``problems[i]`` at ``results[i]`` on the
    configured path; None where the system is singular."""
    if cfg.backend != "gtsam":
        return marginals_many(problems, results, variables)
    out: list[NDArray | None] = []
    for p, r, v in zip(problems, results, variables):
        try:
            out.append(problem_marginals(p, r.x, v, cfg=cfg))
        except ConvergenceError:
            out.append(None)
    return out
