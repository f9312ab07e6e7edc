r"""A factor graph as arrays: one factor *set* per factor type, each linearised in one numpy pass.

Issue 12: a GTSAM ``CustomFactor`` costs a Python call per factor per linearisation, and reading
``gtsam.Values`` back costs one call per variable. A :class:`Problem` holds the same graph as
arrays instead: ``Point2`` variables (positions, m; velocities, m/s) in one ``(n, 2)`` array, and
per factor type a set that returns the whitened residuals and Jacobians of all its factors at once
(:meth:`FactorSet.linearize`). :mod:`socialfg.graph.batched` assembles and solves them.

Every set also builds its GTSAM factors (:meth:`FactorSet.add_to`), so one problem gives both
paths: :meth:`Problem.to_gtsam` is the reference (built-in factors and the ``CustomFactor`` s of
:mod:`socialfg.factors`), which tests hold the batched path against, value by value.

Conventions (those of GTSAM): a factor's error is :math:`\tfrac12\|r\|^2` of its whitened residual
:math:`r` (for a robust model :math:`\rho(\|r\|)`); its linearisation is :math:`r + J\delta`, with
robust factors reweighted by :math:`\sqrt{w(\|r\|)}` (GTSAM's ``Robust::WhitenSystem``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar

import gtsam
import numpy as np
from numpy.typing import NDArray

from socialfg.errors import InputError
from socialfg.factors import OcclusionSurface, TieSurface, make_occlusion_factor, make_tie_factor
from socialfg.factors.tie import SQRT_OFFSET, tie_residual_values, tie_residuals


@dataclass(frozen=True)
class Linearised:
    """Whitened linearisation of m factors with d residual rows over k ``Point2`` variables each.

    Attributes:
        var: (m, k) int64 variable indices.
        jac: (m, d, k, 2) float64 whitened Jacobians.
        res: (m, d) float64 whitened residuals (reweighted for robust factors).
    """

    var: NDArray
    jac: NDArray
    res: NDArray


class FactorSet:
    """One factor type over many variables (module docstring).

    Subclasses are dataclasses; ``VAR_FIELDS`` names their variable-index arrays (the first is
    the factor's own variable, which says which sub-problem a factor of a merged problem belongs
    to), every other array field holds one row per factor, and the scalar fields are shared.
    """

    VAR_FIELDS: ClassVar[tuple[str, ...]] = ()

    def linearize(self, x: NDArray) -> Linearised:  # pragma: no cover - interface
        raise NotImplementedError

    def errors(self, x: NDArray) -> NDArray:  # pragma: no cover - interface
        """(m,) each factor's error at ``x``."""
        raise NotImplementedError

    def add_to(self, graph: gtsam.NonlinearFactorGraph, keys: NDArray) -> None:  # pragma: no cover
        raise NotImplementedError

    def error(self, x: NDArray) -> float:
        """The set's error at ``x``."""
        return float(self.errors(x).sum())

    def variables(self) -> NDArray:
        """Every variable index the set's factors touch (with repeats)."""
        return np.concatenate([getattr(self, f) for f in self.VAR_FIELDS])

    def owner(self) -> NDArray:
        """(m,) the first variable of each factor."""
        return getattr(self, self.VAR_FIELDS[0])

    def signature(self) -> tuple:
        """What sets must share to be merged: the class and every scalar (or object) field."""
        return (type(self),) + tuple((f.name, id(v) if not isinstance(v, (int, float, str)) else v)
                                     for f in fields(self) if f.init
                                     for v in [getattr(self, f.name)] if not isinstance(v, np.ndarray))

    @classmethod
    def concat(cls, sets: list["FactorSet"], offsets: list[int]) -> "FactorSet":
        """One set of the factors of ``sets`` (same :meth:`signature`), with the variable indices of
        ``sets[i]`` shifted by ``offsets[i]``."""
        kw = {}
        for f in fields(cls):
            if not f.init:
                continue
            first = getattr(sets[0], f.name)
            if f.name in cls.VAR_FIELDS:
                kw[f.name] = np.concatenate([getattr(s, f.name) + o for s, o in zip(sets, offsets)])
            elif isinstance(first, np.ndarray):
                kw[f.name] = np.concatenate([np.asarray(getattr(s, f.name)) for s in sets])
            else:
                kw[f.name] = first
        return cls(**kw)

    def __len__(self) -> int:
        return len(self.owner())


def _robust_weight_and_loss(norm: NDArray, robust: str, k: float) -> tuple[NDArray, NDArray]:
    """GTSAM's m-estimators (``noiseModel.mEstimator``): weight w(|r|) and loss rho(|r|)."""
    if robust == "none":
        return np.ones_like(norm), 0.5 * norm * norm
    if robust == "huber":
        inside = norm <= k
        w = np.where(inside, 1.0, k / np.maximum(norm, 1e-300))
        return w, np.where(inside, 0.5 * norm * norm, k * norm - 0.5 * k * k)
    if robust == "cauchy":
        return k * k / (k * k + norm * norm), 0.5 * k * k * np.log1p(norm * norm / (k * k))
    raise InputError(f"robust model: expected 'none', 'huber' or 'cauchy', found {robust!r}")


@dataclass
class Point2Priors(FactorSet):
    """``PriorFactorPoint2`` on variables ``var`` at ``mean``, isotropic ``sigma`` (m or m/s),
    optionally robust (``robust``: ``"none"``, ``"huber"``, ``"cauchy"``; ``robust_k`` in sigmas)."""

    VAR_FIELDS: ClassVar[tuple[str, ...]] = ("var",)
    var: NDArray
    mean: NDArray
    sigma: float
    robust: str = "none"
    robust_k: float = 1.345

    def _whitened(self, x: NDArray) -> NDArray:
        return (x[self.var] - self.mean) / self.sigma

    def linearize(self, x: NDArray) -> Linearised:
        r = self._whitened(x)
        w, _ = _robust_weight_and_loss(np.linalg.norm(r, axis=1), self.robust, self.robust_k)
        s = np.sqrt(w)
        jac = np.zeros((len(r), 2, 1, 2))
        jac[:, 0, 0, 0] = jac[:, 1, 0, 1] = s / self.sigma
        return Linearised(self.var[:, None], jac, r * s[:, None])

    def errors(self, x: NDArray) -> NDArray:
        return _robust_weight_and_loss(np.linalg.norm(self._whitened(x), axis=1), self.robust, self.robust_k)[1]

    def noise_model(self) -> gtsam.noiseModel.Base:
        base = gtsam.noiseModel.Isotropic.Sigma(2, self.sigma)
        if self.robust == "none":
            return base
        est = (gtsam.noiseModel.mEstimator.Huber if self.robust == "huber" else gtsam.noiseModel.mEstimator.Cauchy)
        return gtsam.noiseModel.Robust.Create(est.Create(self.robust_k), base)

    def add_to(self, graph: gtsam.NonlinearFactorGraph, keys: NDArray) -> None:
        model = self.noise_model()
        for v, m in zip(self.var.tolist(), self.mean):
            graph.add(gtsam.PriorFactorPoint2(int(keys[v]), gtsam.Point2(*m), model))



@dataclass
class StatePriors(FactorSet):
    r"""Joint Gaussian prior on (position, velocity) pairs: :math:`r = R\,([x; v] - \mu)`,
    :math:`R^\top R = P^{-1}` (the tracker's filtered posterior; GTSAM: a ``LinearContainerFactor``)."""

    VAR_FIELDS: ClassVar[tuple[str, ...]] = ("xvar", "vvar")
    xvar: NDArray
    vvar: NDArray
    mean: NDArray  # (m, 4)
    sqrt_info: NDArray  # (m, 4, 4)

    def linearize(self, x: NDArray) -> Linearised:
        d = np.concatenate([x[self.xvar], x[self.vvar]], axis=1) - self.mean
        res = np.einsum("mab,mb->ma", self.sqrt_info, d)
        jac = self.sqrt_info.reshape(-1, 4, 2, 2)  # columns (x0, x1, v0, v1) -> k = 2 variables of 2
        return Linearised(np.stack([self.xvar, self.vvar], axis=1), jac, res)

    def errors(self, x: NDArray) -> NDArray:
        d = np.concatenate([x[self.xvar], x[self.vvar]], axis=1) - self.mean
        res = np.einsum("mab,mb->ma", self.sqrt_info, d)
        return 0.5 * np.sum(res * res, axis=1)

    def add_to(self, graph: gtsam.NonlinearFactorGraph, keys: NDArray) -> None:
        unit = gtsam.noiseModel.Unit.Create(4)
        for xv, vv, mu, r in zip(self.xvar.tolist(), self.vvar.tolist(), self.mean, self.sqrt_info):
            xk, vk = int(keys[xv]), int(keys[vv])
            jf = gtsam.JacobianFactor(xk, r[:, :2], vk, r[:, 2:], np.zeros(4), unit)
            lin = gtsam.Values()
            lin.insert(xk, gtsam.Point2(*mu[:2]))
            lin.insert(vk, gtsam.Point2(*mu[2:]))
            graph.add(gtsam.LinearContainerFactor(jf, lin))



@dataclass
class WnoaMotions(FactorSet):
    r"""GTSAM's ``WnoaMotionFactorPoint2`` between states (x1, v1) at t1 and (x2, v2) at t2:
    :math:`e = [x_2 - x_1 - \Delta t\, v_1;\ v_2 - v_1]` whitened by :math:`Q(\Delta t)`
    (:func:`~socialfg.graph.noise.wnoa_covariance`, PSD ``qc`` per axis)."""

    VAR_FIELDS: ClassVar[tuple[str, ...]] = ("x2", "v2", "x1", "v1")
    x1: NDArray
    v1: NDArray
    x2: NDArray
    v2: NDArray
    t1: NDArray
    t2: NDArray
    qc: float
    _w: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dt = np.asarray(self.t2, dtype=np.float64) - np.asarray(self.t1, dtype=np.float64)
        if np.any(~(dt > 0)):
            raise InputError("WnoaMotions: every step needs t2 > t1")
        q1 = self.qc * np.stack([np.stack([dt**3 / 3.0, dt**2 / 2.0], -1), np.stack([dt**2 / 2.0, dt], -1)], -2)
        l1 = np.linalg.cholesky(np.linalg.inv(q1)).transpose(0, 2, 1)  # W1^T W1 = Q1^-1, (m, 2, 2)
        self._w = l1  # Q = Q1 (x) I2, so the whitening is W1 (x) I2
        self._dt = dt

    def _res(self, x: NDArray) -> tuple[NDArray, NDArray]:
        ep = x[self.x2] - x[self.x1] - self._dt[:, None] * x[self.v1]
        ev = x[self.v2] - x[self.v1]
        w = self._w
        rp = w[:, 0, 0, None] * ep + w[:, 0, 1, None] * ev
        rv = w[:, 1, 0, None] * ep + w[:, 1, 1, None] * ev
        return rp, rv

    def linearize(self, x: NDArray) -> Linearised:
        rp, rv = self._res(x)
        m = len(self.x1)
        w, dt = self._w, self._dt
        # unwhitened d e / d (x1, v1, x2, v2), per axis: e_p = x2 - x1 - dt v1, e_v = v2 - v1
        de = np.zeros((m, 2, 4))
        de[:, 0, 0], de[:, 0, 1], de[:, 0, 2] = -1.0, -dt, 1.0
        de[:, 1, 1], de[:, 1, 3] = -1.0, 1.0
        a = np.einsum("mij,mjk->mik", w, de)  # (m, 2 rows [p, v], 4 variables), same for both axes
        jac = np.zeros((m, 4, 4, 2))  # rows (p_x, p_y, v_x, v_y)
        for row, (blk, axis) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            jac[:, row, :, axis] = a[:, blk, :]
        res = np.concatenate([rp, rv], axis=1)
        return Linearised(np.stack([self.x1, self.v1, self.x2, self.v2], axis=1), jac, res)

    def errors(self, x: NDArray) -> NDArray:
        rp, rv = self._res(x)
        return 0.5 * (np.sum(rp * rp, axis=1) + np.sum(rv * rv, axis=1))

    def add_to(self, graph: gtsam.NonlinearFactorGraph, keys: NDArray) -> None:
        psd = np.full(2, self.qc)
        for a, b, c, d, t1, t2 in zip(self.x1.tolist(), self.v1.tolist(), self.x2.tolist(), self.v2.tolist(),
                                      np.asarray(self.t1).tolist(), np.asarray(self.t2).tolist()):
            graph.add(gtsam.WnoaMotionFactorPoint2(gtsam.StateData(int(keys[a]), int(keys[b]), t1),
                                                   gtsam.StateData(int(keys[c]), int(keys[d]), t2), psd))



@dataclass
class TieFactors(FactorSet):
    """Histogram tie factors of one surface (:func:`socialfg.factors.make_tie_factor`): agent i's
    position ``xi`` and velocity ``vi``, agent j's position ``xj``; 1-D residual / ``sigma``."""

    VAR_FIELDS: ClassVar[tuple[str, ...]] = ("xj", "xi", "vi")
    xi: NDArray
    vi: NDArray
    xj: NDArray
    surface: TieSurface
    sigma: float = 1.0
    offset: float = SQRT_OFFSET

    def _eval(self, x: NDArray):
        return tie_residuals(self.surface, x[self.xi], x[self.vi], x[self.xj], offset=self.offset)

    def linearize(self, x: NDArray) -> Linearised:
        r, j_xi, j_vi, j_xj = self._eval(x)
        jac = np.stack([j_xi, j_vi, j_xj], axis=1)[:, None] / self.sigma  # (m, 1, 3, 2)
        return Linearised(np.stack([self.xi, self.vi, self.xj], axis=1), jac, r[:, None] / self.sigma)

    def errors(self, x: NDArray) -> NDArray:
        r = tie_residual_values(self.surface, x[self.xi], x[self.vi], x[self.xj], offset=self.offset) / self.sigma
        return 0.5 * r * r

    def add_to(self, graph: gtsam.NonlinearFactorGraph, keys: NDArray) -> None:
        for a, b, c in zip(self.xi.tolist(), self.vi.tolist(), self.xj.tolist()):
            graph.add(make_tie_factor(self.surface, int(keys[a]), int(keys[b]), int(keys[c]), sigma=self.sigma,
                                      offset=self.offset))



@dataclass
class OcclusionFactors(FactorSet):
    """Occlusion factors (:func:`socialfg.factors.make_occlusion_factor`) on positions ``u``:
    residual d(u) / ``sigma_m``."""

    VAR_FIELDS: ClassVar[tuple[str, ...]] = ("u",)
    u: NDArray
    surface: OcclusionSurface
    sigma_m: float

    def linearize(self, x: NDArray) -> Linearised:
        d, g = self.surface.distances_and_gradients(x[self.u])
        return Linearised(self.u[:, None], (g / self.sigma_m)[:, None, None, :], d[:, None] / self.sigma_m)

    def errors(self, x: NDArray) -> NDArray:
        return 0.5 * (self.surface.distance(x[self.u]) / self.sigma_m) ** 2

    def add_to(self, graph: gtsam.NonlinearFactorGraph, keys: NDArray) -> None:
        for v in self.u.tolist():
            graph.add(make_occlusion_factor(self.surface, int(keys[v]), sigma_m=self.sigma_m))



@dataclass
class Problem:
    """A graph as arrays (module docstring).

    Attributes:
        keys: (n,) int64 the GTSAM key of each variable (for the reference path and messages).
        x0: (n, 2) float64 initial values.
        factors: the factor sets.
        chain: the window's track/slot layout, for the chain solver (None: a general graph).
    """

    keys: NDArray
    x0: NDArray
    factors: list[FactorSet]
    chain: object | None = None  # a ChainLayout (socialfg.graph.chain) when the graph is a tracker window

    @property
    def n(self) -> int:
        return len(self.keys)

    def used(self) -> NDArray:
        """(n,) bool: the variables some factor touches (GTSAM's graph.keyVector())."""
        mask = np.zeros(self.n, dtype=bool)
        for f in self.factors:
            mask[f.variables()] = True
        return mask

    def error(self, x: NDArray) -> float:
        """The graph's nonlinear error at ``x`` (GTSAM's ``graph.error``)."""
        return float(sum(f.error(x) for f in self.factors if len(f)))

    def to_gtsam(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The same graph with GTSAM factors (the reference path) and its initial ``Values``."""
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        for k, p in zip(self.keys.tolist(), self.x0):
            values.insert(int(k), gtsam.Point2(*p))
        for f in self.factors:
            if len(f):
                f.add_to(graph, self.keys)
        return graph, values

    def values_array(self, values: gtsam.Values) -> NDArray:
        """(n, 2) the variables of a GTSAM ``Values`` in this problem's order."""
        return np.array([values.atPoint2(int(k)) for k in self.keys.tolist()], dtype=np.float64).reshape(-1, 2)


class Variables:
    """Registry of ``Point2`` variables while a problem is built: GTSAM key -> index, initial value."""

    def __init__(self) -> None:
        self._index: dict[int, int] = {}
        self._keys: list[int] = []
        self._x: list[NDArray] = []

    def add(self, key: int, value: NDArray) -> int:
        """Index of ``key``, inserted with ``value`` the first time."""
        i = self._index.get(key)
        if i is None:
            i = self._index[key] = len(self._keys)
            self._keys.append(int(key))
            self._x.append(np.asarray(value, dtype=np.float64).reshape(2))
        return i

    def add_many(self, keys: NDArray, values: NDArray) -> NDArray:
        """(m,) indices of new, distinct ``keys`` with (m, 2) ``values``."""
        start = len(self._keys)
        for j, k in enumerate(np.asarray(keys).tolist()):
            if k in self._index:
                raise InputError(f"Variables.add_many: key {k} is already a variable")
            self._index[k] = start + j
        self._keys.extend(int(k) for k in np.asarray(keys).tolist())
        self._x.extend(np.asarray(values, dtype=np.float64).reshape(-1, 2))
        return np.arange(start, len(self._keys), dtype=np.int64)

    def index(self, key: int) -> int:
        return self._index[key]

    def problem(self, factors: list[FactorSet]) -> Problem:
        x0 = np.array(self._x, dtype=np.float64).reshape(-1, 2)
        return Problem(np.array(self._keys, dtype=np.int64), x0, [f for f in factors if len(f)])


def merge_problems(problems: list[Problem]) -> tuple[Problem, NDArray, NDArray]:
    """Independent problems as one (their variables side by side, sets of one signature merged):
    the batch that :func:`~socialfg.graph.batched.levenberg_marquardt_many` solves in lockstep.

    Returns:
        (merged problem, (G + 1,) variable offsets of the problems, (n,) problem of each variable).
    """
    sizes = np.array([p.n for p in problems], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    groups: dict[tuple, list[tuple[FactorSet, int]]] = {}
    for p, off in zip(problems, offsets[:-1].tolist()):
        for f in p.factors:
            groups.setdefault(f.signature(), []).append((f, off))
    factors = [type(fs[0][0]).concat([f for f, _ in fs], [o for _, o in fs]) for fs in groups.values()]
    keys = np.concatenate([p.keys for p in problems]) if problems else np.zeros(0, np.int64)
    x0 = np.concatenate([p.x0 for p in problems]) if problems else np.zeros((0, 2))
    owner = np.repeat(np.arange(len(problems)), sizes)
    return Problem(keys, x0, factors), offsets, owner
