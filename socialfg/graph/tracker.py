r"""The factor-graph tracker: tracks kept alive through occlusion by their motion and social ties.

Paper Fig. "Occlusion- and Socially-aware Object Tracking" made a tracker. Composition (Stone Soup
style, :class:`socialfg.tracking.base.Tracker` protocol):

- **front end**: a :class:`~socialfg.tracking.VanillaMOT` with the constant-velocity model, the
  process noise of the graph's WNOA motion (``graph.motion_qc``), and deletion adapted to occlusion:
  a coasting track lives up to ``graph.tracker_max_coast_s`` (default 3 s, Vanilla-MOT: 1.5 s) while
  its estimate stays where the LiDAR cannot see, and dies after ``tracking.max_coast_in_view_s``
  in cells the LiDAR saw free (the person would have been detected there). It does association
  (gated Hungarian), birth, confirmation and deletion;
- **back end**: every step, one GTSAM graph over the last ``graph.window_s`` seconds of every
  published track (:func:`window_graph`): per track and slot a position and a velocity, the
  matched detections as robust priors, ``WnoaMotionFactorPoint2`` between slots, the filtered
  posterior of the track's first slot in the window as its prior (the forgotten past), and at
  the current slot social tie factors from each *coasting* track's nearest neighbours (strong or
  absent, classified on the window like the imputation's ties). It is solved by the Python LM of
  :mod:`socialfg.graph.solve`; the current slot's estimates replace the front end's means
  (:meth:`VanillaMOT.correct`), so an occluded person is predicted along with the people they walk
  with, and is found again by the gate when they reappear.

Choices (docs/choices.md): ties are attached to coasting tracks only, because a detected track is
pinned by its detection and its ties would cost 40 µs per factor for no change; the tie is in the
frame of the neighbour (heading from its velocity variable), the factor of :mod:`socialfg.factors`.
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import gtsam
import numpy as np
from numpy.typing import NDArray

from socialfg.config import Config, GraphConfig, TiesConfig, TrackingConfig
from socialfg.errors import ConvergenceError, InputError
from socialfg.graph.build import TieSurfaces, _tie_sets, nearest_neighbours
from socialfg.graph.chain import ChainLayout
from socialfg.graph.keys import keys_array
from socialfg.graph.problem import Point2Priors, Problem, StatePriors, WnoaMotions
from socialfg.graph.batched import solve_problem
from socialfg.ties import classify_window, window_arrays
from socialfg.tracking import VanillaMOT
from socialfg.types import BlindSpotGrid, Detections, Tracks

MIN_PRIOR_SIGMA = 1e-3  # floor on the first-slot prior's sigmas (a converged filter can be very sure)


@dataclass(frozen=True, slots=True)
class Slot:
    """One step of the window: the published tracks and what the graph knows of them.

    Attributes:
        t: seconds.
        track_id: (K,) int64 published ids.
        z: (K, 2) metres, the matched detection (NaN when coasting).
        pos, vel: (K, 2) the current best estimate (m, m/s), updated by each solve.
        cov: (K, 4, 4) the front end's filtered covariance of (x, y, vx, vy) at this slot.
    """

    t: float
    track_id: NDArray
    z: NDArray
    pos: NDArray
    vel: NDArray
    cov: NDArray


def tie_classes(slots: list[Slot], *, cfg: TiesConfig) -> NDArray:
    """(K, K) bool strong ties between the current slot's tracks, from their window estimates
    (:func:`socialfg.ties.classify_window`, the rules the imputation uses)."""
    pos_w, head_w = window_arrays(slots, slots[-1].track_id, still_speed_mps=cfg.still_speed_mps)
    _, strong = classify_window(pos_w, head_w, cfg=cfg)
    return strong


def state_prior(xk: int, vk: int, pos: NDArray, vel: NDArray, cov: NDArray) -> gtsam.NonlinearFactor:
    r"""Joint Gaussian prior on a (position, velocity) pair with the filter's full 4x4 covariance.

    A ``LinearContainerFactor`` around :math:`\|R\,[\delta x; \delta v]\|^2`, :math:`R^\top R = P^{-1}`,
    linearised at the prior mean: exact for ``Point2`` variables (a vector space). Why not two
    ``PriorFactorPoint2``: they drop the position-velocity correlation of a filtered track, and
    with it the window's current estimate drifts from the filter's (measured: IDF1 0.508 vs 0.553).
    """
    graph = gtsam.NonlinearFactorGraph()
    StatePriors(np.array([0]), np.array([1]), np.concatenate([pos, vel])[None], prior_sqrt_info(cov[None])
                ).add_to(graph, np.array([xk, vk]))
    return graph.at(0)


def prior_sqrt_info(cov: NDArray) -> NDArray:
    r"""(m, 4, 4) :math:`R` with :math:`R^\top R = (P + \epsilon^2 I)^{-1}` of (m, 4, 4) filtered
    covariances (symmetrised, floored at :data:`MIN_PRIOR_SIGMA`)."""
    c = np.asarray(cov, dtype=np.float64)
    c = 0.5 * (c + c.transpose(0, 2, 1)) + np.eye(4) * MIN_PRIOR_SIGMA**2
    return np.linalg.cholesky(np.linalg.inv(c)).transpose(0, 2, 1)


def window_problem(slots: list[Slot], strong: NDArray, surfaces: TieSurfaces | None, *, cfg: GraphConfig,
                   n_neighbours: int, r_max_m: float) -> Problem:
    """The tracker's sliding-window graph (module docstring, back end), as arrays.

    Variables: every slot's positions, then every slot's velocities, in slot order.

    Args:
        slots: the window, oldest first; a track's slots are consecutive (published tracks are
            published every step until deleted).
        strong: (K, K) bool tie classes of the last slot's tracks.
        surfaces: tie cost surfaces (None: no tie factors, motion and detections only).
        cfg: graph settings.
        n_neighbours, r_max_m: tie factors per coasting track, from its nearest tracks within r_max.
    Returns:
        the :class:`~socialfg.graph.problem.Problem`; its initial values are the slots' estimates.
    """
    ids = np.concatenate([s.track_id for s in slots]).astype(np.int64)
    slot = np.concatenate([np.full(len(s.track_id), k, dtype=np.int64) for k, s in enumerate(slots)])
    t = np.concatenate([np.full(len(s.track_id), s.t) for s in slots])
    z = np.concatenate([s.z for s in slots]).reshape(-1, 2)
    pos = np.concatenate([s.pos for s in slots]).reshape(-1, 2)
    vel = np.concatenate([s.vel for s in slots]).reshape(-1, 2)
    n = len(ids)
    xvar, vvar = np.arange(n), n + np.arange(n)
    keys = np.concatenate([keys_array("x", ids, slot), keys_array("v", ids, slot)])
    # previous row of the same track (rows are in slot order; a stable sort by id keeps it)
    order = np.argsort(ids, kind="stable")
    same = ids[order][1:] == ids[order][:-1]
    prev = np.full(n, -1, dtype=np.int64)
    prev[order[1:][same]] = order[:-1][same]
    first = prev < 0
    cov = np.concatenate([s.cov for s in slots]).reshape(-1, 4, 4)
    factors = [StatePriors(xvar[first], vvar[first], np.concatenate([pos, vel], axis=1)[first],
                           prior_sqrt_info(cov[first]))]
    seen = ~first & np.isfinite(z[:, 0])
    factors.append(Point2Priors(xvar[seen], z[seen], cfg.detection_sigma_m, cfg.robust, cfg.robust_k))
    step = np.flatnonzero(~first)
    if len(step):
        p = prev[step]
        factors.append(WnoaMotions(xvar[p], vvar[p], xvar[step], vvar[step], t[p], t[step], cfg.motion_qc))
    now = slots[-1]
    coasting = np.flatnonzero(~np.isfinite(now.z[:, 0]))
    tied_rows = np.zeros(0, dtype=np.int64)
    if surfaces is not None and len(coasting) and len(now.track_id) > 1:
        base = n - len(now.track_id)  # the last slot's rows
        nbs = nearest_neighbours(now.pos, now.pos, k=n_neighbours, r_max_m=r_max_m, exclude_self=True)
        pairs = [(i, j) for j in coasting.tolist() for i in nbs[j].tolist()]
        if pairs:
            i, j = (np.array(c, dtype=np.int64) for c in zip(*pairs))
            factors += _tie_sets(base + i, n + base + i, base + j, strong[i, j], surfaces, cfg.tracker_tie_sigma)
            tied_rows = np.concatenate([base + i, base + j])
    layout = ChainLayout(ids, slot, len(slots), tied_rows)
    return Problem(keys, np.concatenate([pos, vel]), [f for f in factors if len(f)], chain=layout)


def window_graph(slots: list[Slot], strong: NDArray, surfaces: TieSurfaces | None, *, cfg: GraphConfig,
                 n_neighbours: int, r_max_m: float) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """:func:`window_problem` as a GTSAM graph and its initial values (the reference path)."""
    return window_problem(slots, strong, surfaces, cfg=cfg, n_neighbours=n_neighbours, r_max_m=r_max_m).to_gtsam()


def front_end_config(tracking: TrackingConfig, graph: GraphConfig) -> TrackingConfig:
    """The front end's settings: ``tracking`` with the CV model at the graph's WNOA density and the
    occlusion-aware coasting limit ``graph.tracker_max_coast_s`` (module docstring)."""
    return dataclasses.replace(tracking, motion_model="cv", accel_noise_std=math.sqrt(graph.motion_qc),
                               max_coast_s=graph.tracker_max_coast_s)


class GraphTracker:
    """Vanilla-MOT front end + sliding-window factor-graph back end (module docstring).

    Satisfies :class:`socialfg.tracking.base.Tracker`.

    Args:
        tracking: the front end's settings (gate, birth, in-view deletion, measurement noise).
        graph: window, WNOA density, robust detections, LM, ``tracker_*`` settings.
        ties: tie classification rules (``t_c`` window, ``r_max``, ...).
        surfaces: the learned tie model's cost surfaces; None tracks with motion only (ablation).
    """

    def __init__(self, tracking: TrackingConfig, graph: GraphConfig, ties: TiesConfig,
                 surfaces: TieSurfaces | None) -> None:
        self.graph_cfg, self.ties_cfg, self.surfaces = graph, ties, surfaces
        self.front = VanillaMOT(front_end_config(tracking, graph))
        self.reset()

    @staticmethod
    def from_config(cfg: Config, surfaces: TieSurfaces) -> "GraphTracker":
        """The tracker of method ``fg`` for ``cfg``: ties unless ``graph.tracker_ties`` is false."""
        return GraphTracker(cfg.tracking, cfg.graph, cfg.ties, surfaces if cfg.graph.tracker_ties else None)

    def reset(self) -> None:
        """Forget every track and the window."""
        self.front.reset()
        self._slots: deque[Slot] = deque()
        self.last_error = 0.0

    def step(self, detections: Detections, *, t: float, blind: BlindSpotGrid | None = None) -> Tracks:
        """Advance to ``t`` with one scan's detections: front end, then the window graph.

        Args and returns as :meth:`VanillaMOT.step`; positions and velocities are the graph's.
        Raises:
            InputError: ``t`` not after the previous step's (the WNOA motion needs dt > 0).
        """
        if self._slots and not float(t) > self._slots[-1].t:
            raise InputError(f"GraphTracker.step: t = {t} s must be after the previous step's {self._slots[-1].t} s")
        tracks = self.front.step(detections, t=t, blind=blind)
        ids, z = self.front.measurements()
        self._slots.append(Slot(float(t), ids, z, tracks.pos.copy(), tracks.vel.copy(), tracks.cov.copy()))
        while self._slots and self._slots[0].t < t - self.graph_cfg.window_s - 1e-9:
            self._slots.popleft()
        if len(ids) == 0:
            return tracks
        pos, vel = self._solve()
        self.front.correct(ids, pos, vel)
        return dataclasses.replace(tracks, pos=pos, vel=vel)

    def _solve(self) -> tuple[NDArray, NDArray]:
        """Build and solve the window graph; write the estimates back into the slots."""
        cfg = self.graph_cfg
        slots = self._live_slots()
        strong = tie_classes(slots, cfg=self.ties_cfg) if self.surfaces is not None else None
        problem = window_problem(slots, strong, self.surfaces, cfg=cfg, n_neighbours=cfg.tracker_neighbours,
                                 r_max_m=self.ties_cfg.r_max_m)
        now = slots[-1]
        try:
            res = solve_problem(problem, cfg=cfg)
        except ConvergenceError:
            return now.pos, now.vel  # keep the filter's estimate for this step
        self.last_error = res.error
        n = len(problem.keys) // 2
        start = 0
        for s in slots:
            m = len(s.track_id)
            s.pos[:] = res.x[start:start + m]
            s.vel[:] = res.x[n + start:n + start + m]
            start += m
        self._slots = deque(slots)
        return now.pos.copy(), now.vel.copy()

    def _live_slots(self) -> list[Slot]:
        """The window restricted to the tracks still published (deleted tracks leave the graph)."""
        live = self._slots[-1].track_id
        out = []
        for s in self._slots:
            keep = np.isin(s.track_id, live)
            if keep.all():
                out.append(s)
            elif keep.any():
                out.append(Slot(s.t, s.track_id[keep], s.z[keep], s.pos[keep], s.vel[keep], s.cov[keep]))
        return out

