r"""Offline smoother, stage 3: the whole-recording factor graph of every re-linked track.

Per track (a *span*: every step from its first to its last state, detected or not) and step
:math:`k`, a position :math:`x_k` and a velocity :math:`v_k` (``Point2``, world frame), with

1. the detection at :math:`k`, where there is one, as a robust prior
   (:func:`socialfg.graph.noise.detection_noise`: ``graph.detection_sigma_m``, Huber);
2. ``WnoaMotionFactorPoint2`` between consecutive steps (white noise on acceleration of spectral
   density ``qc``, the prior of a walking person);
3. a weak zero-mean prior on the first velocity, :math:`\sigma` = ``vel_prior_sigma`` (so a span
   whose detections are all at one instant still has a defined state);
4. on each undetected state with a crowd-flow velocity (``Span.vprior``), a prior of that
   velocity, :math:`\sigma` = ``flow_sigma``: the hidden person walks with the people around them;
5. where an undetected state of the solution of 1-4 lies more than ``free_tol_m`` deep in space its
   scan saw free, the occlusion factor of :mod:`socialfg.factors.occlusion`
   (:class:`TolerantSurface`) on every undetected state of that track deeper than half that:
   a person who was not detected stood where the LiDAR could not see. Choice: the factors are
   evidence about the undetected states only; if honouring them moves one of the track's detected
   states more than ``occlusion_max_shift_m`` from the solution of 1-4, the free space they read
   contradicts the person's own detections (a missed return on the person: real scanners drop
   out on legs, and a ray without a return counts as seen free), so the track keeps the solution
   of 1-4.

Steps 1-4 are all built-in factors, so every track is solved at once in one graph by gtsam's own
Levenberg-Marquardt (C++); the tracks that need step 4 are re-solved one graph each by the Python
LM of :mod:`socialfg.graph.solve`, starting from the first solution (a custom factor makes gtsam's
C++ optimisers copy the values at every callback). On HERMES the visibility-aware tracklets and
links leave almost no bridged state that deep (48 of 4777 on the bo-360 training robots, 57
without the factor), so step 5 is a safety net. Covariances: the joint marginal of
:math:`(x_k, v_k)` from ``gtsam.Marginals`` of the graph each track was last solved in.

Keys: :func:`~socialfg.graph.keys.x_key` / :func:`~socialfg.graph.keys.v_key` with agent
``span * 1000 + k // 1000`` and slot ``k % 1000``, so a span may be longer than the 1000 slots of
one key agent.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gtsam
import numpy as np
from numpy.typing import NDArray

from socialfg.config import GraphConfig
from socialfg.errors import ConvergenceError
from socialfg.factors import OcclusionSurface, make_occlusion_factor
from socialfg.graph.keys import SLOTS_PER_AGENT, v_key, x_key
from socialfg.graph.noise import detection_noise
from socialfg.graph.solve import levenberg_marquardt


@dataclass
class Span:
    """One track to smooth: consecutive steps ``first .. first + n - 1``.

    Attributes:
        first: step index of its first state.
        z: (n, 2) float64 metres, the detection at each step, NaN where none.
        init: (n, 4) float64 initial (x, y, vx, vy) of each state.
        vprior: (n, 2) float64 m/s, a prior on the velocity (the crowd's flow), NaN where none.
    """

    first: int
    z: NDArray
    init: NDArray
    vprior: NDArray | None = None

    @property
    def n(self) -> int:
        return len(self.z)


@dataclass
class Smoothed:
    """A span's solution: pos (n, 2) m, vel (n, 2) m/s, cov (n, 4, 4) of (x, y, vx, vy)."""

    pos: NDArray
    vel: NDArray
    cov: NDArray


def keys(span: int, k: int) -> tuple[int, int]:
    """The position and velocity keys of state ``k`` of span ``span`` (module docstring)."""
    agent = span * SLOTS_PER_AGENT + k // SLOTS_PER_AGENT
    return x_key(agent, k % SLOTS_PER_AGENT), v_key(agent, k % SLOTS_PER_AGENT)


def span_graph(i: int, span: Span, times: NDArray, *, graph: GraphConfig, qc: float, vel_prior_sigma: float,
               graph_out: gtsam.NonlinearFactorGraph, values_out: gtsam.Values, flow_sigma: float = 0.0) -> None:
    """Add span ``i``'s factors 1-3 (module docstring) and its initial values to the outputs."""
    det = detection_noise(graph)
    psd = np.full(2, qc)
    flow_noise = gtsam.noiseModel.Isotropic.Sigma(2, flow_sigma) if flow_sigma > 0 else None
    ts = times[span.first:span.first + span.n]
    prev = None
    for k in range(span.n):
        xk, vk = keys(i, k)
        values_out.insert(xk, gtsam.Point2(*span.init[k, :2]))
        values_out.insert(vk, gtsam.Point2(*span.init[k, 2:]))
        if np.isfinite(span.z[k, 0]):
            graph_out.add(gtsam.PriorFactorPoint2(xk, gtsam.Point2(*span.z[k]), det))
        if flow_sigma > 0 and span.vprior is not None and np.isfinite(span.vprior[k, 0]):
            graph_out.add(gtsam.PriorFactorPoint2(vk, gtsam.Point2(*span.vprior[k]), flow_noise))
        if prev is None:
            graph_out.add(gtsam.PriorFactorPoint2(vk, gtsam.Point2(0.0, 0.0),
                                                  gtsam.noiseModel.Isotropic.Sigma(2, vel_prior_sigma)))
        else:
            graph_out.add(gtsam.WnoaMotionFactorPoint2(gtsam.StateData(prev[0], prev[1], float(ts[k - 1])),
                                                       gtsam.StateData(xk, vk, float(ts[k])), psd))
        prev = (xk, vk)


def _optimise(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, max_iter: int) -> gtsam.Values:
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iter)
    params.setRelativeErrorTol(1e-8)  # a linear-Gaussian graph converges to machine precision in 2-3
    params.setAbsoluteErrorTol(1e-10)
    try:
        return gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    except RuntimeError as exc:
        raise ConvergenceError(f"smooth_spans: gtsam's Levenberg-Marquardt failed: {' '.join(str(exc).split())[:200]}") from exc


def _marginals(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> gtsam.Marginals:
    try:
        return gtsam.Marginals(graph, values)
    except RuntimeError as exc:
        raise ConvergenceError(f"smooth_spans: singular system, no marginals: {' '.join(str(exc).split())[:200]}") from exc


def _read(i: int, span: Span, values: gtsam.Values, marginals: gtsam.Marginals | None) -> Smoothed:
    pos, vel, cov = np.empty((span.n, 2)), np.empty((span.n, 2)), np.zeros((span.n, 4, 4))
    for k in range(span.n):
        xk, vk = keys(i, k)
        pos[k], vel[k] = values.atPoint2(xk), values.atPoint2(vk)
        if marginals is not None:
            cov[k] = marginals.jointMarginalCovariance([xk, vk]).fullMatrix()
    return Smoothed(pos, vel, cov)


def smooth_spans(spans: Sequence[Span], times: NDArray, *, graph: GraphConfig, qc: float, vel_prior_sigma: float,
                 max_iter: int, occlusion: Callable[[int], OcclusionSurface | None] | None = None,
                 depth: Callable[[int, NDArray], NDArray] | None = None, free_tol_m: float = 0.25,
                 occlusion_sigma_m: float = 0.1, covariance: bool = True, flow_sigma: float = 0.0,
                 occlusion_max_shift_m: float = np.inf) -> list[Smoothed]:
    """Smooth every span (module docstring).

    Args:
        spans: the tracks.
        times: (T,) float64 seconds of the steps.
        graph: detection noise and m-estimator (``graph.detection_sigma_m``, ``robust``,
            ``robust_k``), the Python LM's damping and tolerance.
        qc: WNOA spectral density, m^2/s^3.
        vel_prior_sigma: first-velocity prior, m/s.
        max_iter: LM iterations at most.
        occlusion: ``occlusion(k)`` -> the occlusion surface of step ``k`` (None: that scan has no
            blind grid); None: no occlusion factors (ablation).
        depth: ``depth(k, pos (n, 2))`` -> (n,) metres inside scan ``k``'s seen-free space
            (needed with ``occlusion``).
        free_tol_m: the occlusion factor's tolerance, metres.
        occlusion_sigma_m: the occlusion factor's sigma, metres.
        covariance: compute the marginal covariances (False: zeros, for tuning runs).
        flow_sigma: sigma of the flow velocity priors, m/s (0: none).
        occlusion_max_shift_m: a track whose occlusion factors move one of its detected states
            farther than this keeps the solution without them (module docstring, step 5).
    Returns:
        One :class:`Smoothed` per span, in order.
    Raises:
        ConvergenceError: gtsam's optimiser or marginals fail (a singular system).
    """
    if not spans:
        return []
    g, v0 = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for i, sp in enumerate(spans):
        span_graph(i, sp, times, graph=graph, qc=qc, vel_prior_sigma=vel_prior_sigma, graph_out=g, values_out=v0,
                   flow_sigma=flow_sigma)
    values = _optimise(g, v0, max_iter)
    out: list[Smoothed | None] = [None] * len(spans)
    if occlusion is not None and depth is not None:
        for i, sp in enumerate(spans):
            out[i] = _with_occlusion(i, sp, times, values, graph=graph, qc=qc, vel_prior_sigma=vel_prior_sigma,
                                     max_iter=max_iter, occlusion=occlusion, depth=depth, tol_m=free_tol_m,
                                     sigma_m=occlusion_sigma_m, covariance=covariance, flow_sigma=flow_sigma,
                                     max_shift_m=occlusion_max_shift_m)
    if any(o is None for o in out):
        marginals = _marginals(g, values) if covariance else None
        for i, sp in enumerate(spans):
            if out[i] is None:
                out[i] = _read(i, sp, values, marginals)
    return out


class TolerantSurface:
    r"""An :class:`OcclusionSurface` seen through a tolerance: :math:`d'(u) = \max(d(u) - \tau, 0)`.

    Choice: a person's centre may lie in cells the LiDAR saw free (rays pass between the legs and
    beside the body), so only a bridged position more than :math:`\tau` (``free_tol_m``, about a
    body radius) inside seen-free space is implausible; the hinge keeps the factor of
    :mod:`socialfg.factors.occlusion` unchanged and silent within the tolerance.
    """

    def __init__(self, surface: OcclusionSurface, tol_m: float) -> None:
        self.surface, self.tol_m = surface, float(tol_m)

    def distance_and_gradient(self, u: NDArray) -> tuple[float, NDArray]:
        d, g = self.surface.distance_and_gradient(u)
        return (d - self.tol_m, g) if d > self.tol_m else (0.0, np.zeros(2))


def _with_occlusion(i: int, span: Span, times: NDArray, values: gtsam.Values, *, graph: GraphConfig, qc: float,
                    vel_prior_sigma: float, max_iter: int, occlusion: Callable[[int], OcclusionSurface | None],
                    depth: Callable[[int, NDArray], NDArray], tol_m: float, sigma_m: float, covariance: bool,
                    flow_sigma: float, max_shift_m: float = np.inf) -> Smoothed | None:
    """Re-solve span ``i`` with occlusion factors if one of its undetected states stands more than
    ``tol_m`` deep in seen-free space at the joint solution ``values``; the factors go on every
    undetected state deeper than ``tol_m / 2``. None (keep the joint solution) when no state is
    that deep, or when the re-solve moves a detected state farther than ``max_shift_m``."""
    free = np.flatnonzero(~np.isfinite(span.z[:, 0]))
    if len(free) == 0:
        return None
    pos = np.array([values.atPoint2(keys(i, int(k))[0]) for k in free])
    d = np.array([depth(span.first + int(k), p[None])[0] for k, p in zip(free, pos)])
    if not np.any(d > tol_m):
        return None
    g, unused = gtsam.NonlinearFactorGraph(), gtsam.Values()
    span_graph(i, span, times, graph=graph, qc=qc, vel_prior_sigma=vel_prior_sigma, graph_out=g, values_out=unused,
               flow_sigma=flow_sigma)
    init = gtsam.Values()  # start from the joint solution
    for k in range(span.n):
        xk, vk = keys(i, k)
        init.insert(xk, values.atPoint2(xk))
        init.insert(vk, values.atPoint2(vk))
    for k in free[d > tol_m / 2].tolist():
        s = occlusion(span.first + k)
        if s is not None:
            g.add(make_occlusion_factor(TolerantSurface(s, tol_m), keys(i, k)[0], sigma_m=sigma_m))
    lm = dataclasses.replace(graph, lm_max_iter=max_iter)
    try:
        res = levenberg_marquardt(g, init, cfg=lm).values
    except ConvergenceError:
        return None
    seen = np.flatnonzero(np.isfinite(span.z[:, 0]))
    if len(seen) and np.isfinite(max_shift_m):
        shift = [np.linalg.norm(res.atPoint2(keys(i, int(k))[0]) - values.atPoint2(keys(i, int(k))[0])) for k in seen]
        if max(shift) > max_shift_m:
            return None
    return _read(i, span, res, _marginals(g, res) if covariance else None)
