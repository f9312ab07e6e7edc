"""Plain data types passed between pipeline stages (frozen dataclasses of numpy arrays).

Conventions (see ``docs/design.md``): N rows, M detections, K communities, V virtual agents,
R rays, P people. float64 unless stated. World frame = the dataset's metric frame after loading;
agent and robot frames have x forward, y left; angles in radians, counter-clockwise, wrapped to
(-pi, pi]. Grids are indexed ``[row, col]`` = ``[iy, ix]``; cell ``(iy, ix)`` has its centre at
``origin + ((ix + 0.5) / cells_per_m, (iy + 0.5) / cells_per_m)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import DataFormatError, ShapeError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def _check(name: str, arr: np.ndarray, shape: tuple, dtype=np.float64, finite: bool = True) -> np.ndarray:
    """Validate shape (``-1`` = any), cast to ``dtype``, check finiteness and freeze."""
    a = np.ascontiguousarray(arr, dtype=dtype)
    if a.ndim != len(shape) or any(s != -1 and s != d for s, d in zip(shape, a.shape)):
        raise ShapeError(f"{name}: expected shape {shape}, found {a.shape}")
    if finite and a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ShapeError(f"{name}: contains NaN or inf")
    a.setflags(write=False)
    return a


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True, slots=True)
class Trajectories:
    """A trajectory table: one row per (frame, agent), sorted by (frame, agent_id), no NaN.

    Attributes:
        frame: (N,) int64, frame index in the source file's numbering.
        t: (N,) float64, seconds.
        agent_id: (N,) int64.
        pos: (N, 2) float64, metres, world frame.
        vel: (N, 2) float64, m/s, world frame.
        fps: frame rate of ``frame`` numbering (frames per second); ``t = frame / fps``.
        source: free text naming the file and format.
    """

    frame: IntArray
    t: FloatArray
    agent_id: IntArray
    pos: FloatArray
    vel: FloatArray
    fps: float
    source: str = ""

    def __post_init__(self) -> None:
        n = len(np.asarray(self.frame))
        _set(self, "frame", _check("Trajectories.frame", self.frame, (n,), np.int64))
        _set(self, "t", _check("Trajectories.t", self.t, (n,)))
        _set(self, "agent_id", _check("Trajectories.agent_id", self.agent_id, (n,), np.int64))
        _set(self, "pos", _check("Trajectories.pos", self.pos, (n, 2)))
        _set(self, "vel", _check("Trajectories.vel", self.vel, (n, 2)))
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ShapeError(f"Trajectories.fps: expected > 0, found {self.fps}")
        if n > 1:
            f, a = self.frame, self.agent_id
            bad = (f[1:] < f[:-1]) | ((f[1:] == f[:-1]) & (a[1:] <= a[:-1]))
            if np.any(bad):
                raise ShapeError("Trajectories: rows must be sorted by (frame, agent_id) without duplicates")

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def frames(self) -> IntArray:
        """(F,) int64 sorted unique frame indices."""
        return np.unique(self.frame)

    @property
    def agents(self) -> IntArray:
        """(P,) int64 sorted unique agent ids."""
        return np.unique(self.agent_id)

    def frame_slice(self, frame: int) -> slice:
        """Row slice of one frame (rows are sorted by frame)."""
        lo = int(np.searchsorted(self.frame, frame, side="left"))
        hi = int(np.searchsorted(self.frame, frame, side="right"))
        return slice(lo, hi)

    def select(self, mask: BoolArray) -> "Trajectories":
        """Rows where ``mask`` is true, as a new table."""
        m = np.asarray(mask, dtype=bool)
        return Trajectories(self.frame[m], self.t[m], self.agent_id[m], self.pos[m], self.vel[m],
                            self.fps, self.source)


@dataclass(frozen=True, slots=True)
class Obstacles:
    """Static obstacles as line segments.

    Attributes:
        segments: (S, 2, 2) float64, metres, world frame; ``segments[s] = [[x1, y1], [x2, y2]]``.
    """

    segments: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 2)))

    def __post_init__(self) -> None:
        seg = np.asarray(self.segments, dtype=np.float64).reshape(-1, 2, 2)
        _set(self, "segments", _check("Obstacles.segments", seg, (-1, 2, 2)))


@dataclass(frozen=True, slots=True)
class Scene:
    """A loaded dataset: trajectories plus the static obstacles known for it."""

    name: str
    trajectories: Trajectories
    obstacles: Obstacles
    path: str = ""
    format: str = ""


@dataclass(frozen=True, slots=True)
class RobotPath:
    """The robot's path: it replays a recorded pedestrian, who leaves the crowd.

    Attributes:
        frame: (T,) int64 frames of the source table.
        t: (T,) float64 seconds.
        pos: (T, 2) float64, metres, world frame.
        heading: (T,) float64, radians, world frame.
        vel: (T, 2) float64, m/s, world frame.
        replaced_id: the agent id the robot replaces.
    """

    frame: IntArray
    t: FloatArray
    pos: FloatArray
    heading: FloatArray
    vel: FloatArray
    replaced_id: int

    def __post_init__(self) -> None:
        n = len(np.asarray(self.frame))
        _set(self, "frame", _check("RobotPath.frame", self.frame, (n,), np.int64))
        _set(self, "t", _check("RobotPath.t", self.t, (n,)))
        _set(self, "pos", _check("RobotPath.pos", self.pos, (n, 2)))
        _set(self, "heading", _check("RobotPath.heading", self.heading, (n,)))
        _set(self, "vel", _check("RobotPath.vel", self.vel, (n, 2)))


@dataclass(frozen=True, slots=True)
class Scan:
    """One 2-D LiDAR scan.

    Attributes:
        t: seconds.
        pose: (3,) float64: x, y metres and theta radians, world frame.
        angles: (R,) float64, radians, robot frame (0 = forward).
        ranges: (R,) float64, metres; ``inf`` = no return (beyond range or dropout). May contain
            NaN only before validation by a detector; the simulator never emits NaN.
        hit_agent: (R,) int64, ground truth: the agent id each ray hit, -1 for a wall or nothing.
            Only the ``oracle`` detector and the evaluation may read it.
    """

    t: float
    pose: FloatArray
    angles: FloatArray
    ranges: FloatArray
    hit_agent: IntArray

    def __post_init__(self) -> None:
        r = len(np.asarray(self.angles))
        _set(self, "pose", _check("Scan.pose", self.pose, (3,)))
        _set(self, "angles", _check("Scan.angles", self.angles, (r,)))
        _set(self, "ranges", _check("Scan.ranges", self.ranges, (r,), finite=False))
        _set(self, "hit_agent", _check("Scan.hit_agent", self.hit_agent, (r,), np.int64))

    def points(self) -> FloatArray:
        """(R', 2) world-frame end points of the rays with a return."""
        ok = np.isfinite(self.ranges)
        a = self.angles[ok] + self.pose[2]
        r = self.ranges[ok]
        return np.stack([self.pose[0] + r * np.cos(a), self.pose[1] + r * np.sin(a)], axis=1)


@dataclass(frozen=True, slots=True)
class GridSpec:
    """A world-aligned regular grid shared by every map around one robot pose.

    Attributes:
        origin: (2,) float64, metres, world frame: lower-left corner of cell (0, 0).
        cells_per_m: cells per metre (paper: 8).
        shape: (H, W) rows (y) and columns (x).
    """

    origin: FloatArray
    cells_per_m: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        _set(self, "origin", _check("GridSpec.origin", self.origin, (2,)))
        _set(self, "shape", (int(self.shape[0]), int(self.shape[1])))

    @staticmethod
    def around(center: FloatArray, *, half_size_m: float, cells_per_m: float) -> "GridSpec":
        """Square grid of side ``2 * half_size_m`` centred on ``center`` (world frame)."""
        n = int(round(2 * half_size_m * cells_per_m))
        c = np.asarray(center, dtype=np.float64)
        return GridSpec(c - n / (2 * cells_per_m), cells_per_m, (n, n))

    @property
    def cell_size_m(self) -> float:
        return 1.0 / self.cells_per_m

    @property
    def cell_area_m2(self) -> float:
        return 1.0 / self.cells_per_m**2

    def xs(self) -> FloatArray:
        """(W,) x coordinates of column centres, metres."""
        return self.origin[0] + (np.arange(self.shape[1]) + 0.5) / self.cells_per_m

    def ys(self) -> FloatArray:
        """(H,) y coordinates of row centres, metres."""
        return self.origin[1] + (np.arange(self.shape[0]) + 0.5) / self.cells_per_m

    def centers(self) -> FloatArray:
        """(H, W, 2) cell centres, metres, world frame."""
        gx, gy = np.meshgrid(self.xs(), self.ys())
        return np.stack([gx, gy], axis=-1)

    def to_index(self, pos: FloatArray) -> tuple[IntArray, IntArray, BoolArray]:
        """Row and column of world points (P, 2) and whether each lies inside the grid."""
        p = np.atleast_2d(np.asarray(pos, dtype=np.float64))
        ix = np.floor((p[:, 0] - self.origin[0]) * self.cells_per_m).astype(np.int64)
        iy = np.floor((p[:, 1] - self.origin[1]) * self.cells_per_m).astype(np.int64)
        inside = (ix >= 0) & (ix < self.shape[1]) & (iy >= 0) & (iy < self.shape[0])
        return iy, ix, inside


@dataclass(frozen=True, slots=True)
class BlindSpotGrid:
    """Visibility map p(v(x)=0) around the robot.

    Attributes:
        grid: the grid.
        p_unseen: (H, W) float64 in [0, 1]: 0 where the LiDAR saw free space, 1 where it could not see.
        seen_free: (H, W) bool, cells crossed by a ray before its hit.
        shadow_range: (H, W) float32 metres or None (float32: it doubles no grid's memory, and a
            micrometre is below any range noise): the range of the return on the ray nearest
            each cell's bearing from the scan's origin (``inf`` where that ray returned nothing or
            the cell is outside the field of view); what casts each cell's shadow
            (:mod:`socialfg.imputation.shadow`). None for a grid not made from a scan.
    """

    grid: GridSpec
    p_unseen: FloatArray
    seen_free: BoolArray
    shadow_range: FloatArray | None = None

    def __post_init__(self) -> None:
        _set(self, "p_unseen", _check("BlindSpotGrid.p_unseen", self.p_unseen, self.grid.shape))
        _set(self, "seen_free", _check("BlindSpotGrid.seen_free", self.seen_free, self.grid.shape, bool))
        if self.shadow_range is not None:
            _set(self, "shadow_range", _check("BlindSpotGrid.shadow_range", self.shadow_range, self.grid.shape,
                                              np.float32, finite=False))


@dataclass(frozen=True, slots=True)
class Detections:
    """People detected in one scan.

    Attributes:
        t: seconds.
        pos: (M, 2) float64, metres, world frame.
        vel: (M, 2) float64, m/s, world frame.
        cov: (M, 2, 2) float64, m^2, position covariance.
        score: (M,) float64 in [0, 1].
        track_id: (M,) int64 identity for the tie history (oracle: the true id; -1 = none).
    """

    t: float
    pos: FloatArray
    vel: FloatArray
    cov: FloatArray
    score: FloatArray
    track_id: IntArray

    def __post_init__(self) -> None:
        m = len(np.asarray(self.pos).reshape(-1, 2))
        _set(self, "pos", _check("Detections.pos", np.asarray(self.pos).reshape(-1, 2), (m, 2)))
        _set(self, "vel", _check("Detections.vel", np.asarray(self.vel).reshape(-1, 2), (m, 2)))
        _set(self, "cov", _check("Detections.cov", np.asarray(self.cov).reshape(-1, 2, 2), (m, 2, 2)))
        _set(self, "score", _check("Detections.score", self.score, (m,)))
        _set(self, "track_id", _check("Detections.track_id", self.track_id, (m,), np.int64))

    def __len__(self) -> int:
        return len(self.pos)


class TrackStatus:
    """Track status codes (int8 in ``Tracks.status``)."""

    TENTATIVE = 0  # born, not yet confirmed by enough hits
    CONFIRMED = 1  # matched to a detection this frame
    COASTING = 2  # confirmed earlier, unmatched this frame (predicted only)
    BRIDGED = 3  # offline only: unmatched this frame, but re-detected later (an occlusion bridged with hindsight)


@dataclass(frozen=True, slots=True)
class Tracks:
    """Tracker output at one time step.

    Attributes:
        t: seconds.
        track_id: (K,) int64, unique over the tracker's lifetime.
        pos: (K, 2) float64, metres, world frame.
        vel: (K, 2) float64, m/s, world frame.
        cov: (K, 4, 4) float64 covariance of (x, y, vx, vy), SI units.
        status: (K,) int8, :class:`TrackStatus` codes.
        hits: (K,) int64 number of detections assigned so far.
        age_s: (K,) float64 seconds since the last assigned detection (0 when matched now).
    """

    t: float
    track_id: IntArray
    pos: FloatArray
    vel: FloatArray
    cov: FloatArray
    status: NDArray[np.int8]
    hits: IntArray
    age_s: FloatArray

    def __post_init__(self) -> None:
        k = len(np.asarray(self.track_id).reshape(-1))
        _set(self, "track_id", _check("Tracks.track_id", np.asarray(self.track_id).reshape(-1), (k,), np.int64))
        _set(self, "pos", _check("Tracks.pos", np.asarray(self.pos).reshape(-1, 2), (k, 2)))
        _set(self, "vel", _check("Tracks.vel", np.asarray(self.vel).reshape(-1, 2), (k, 2)))
        _set(self, "cov", _check("Tracks.cov", np.asarray(self.cov).reshape(-1, 4, 4), (k, 4, 4)))
        _set(self, "status", _check("Tracks.status", np.asarray(self.status).reshape(-1), (k,), np.int8))
        _set(self, "hits", _check("Tracks.hits", np.asarray(self.hits).reshape(-1), (k,), np.int64))
        _set(self, "age_s", _check("Tracks.age_s", np.asarray(self.age_s).reshape(-1), (k,)))

    def __len__(self) -> int:
        return len(self.track_id)


@dataclass(frozen=True, slots=True)
class TieModel:
    """Learned polar histograms of social ties, paper §Social Ties, p(delta | tau, H).

    Attributes:
        r_edges: (Br+1,) float64, metres.
        theta_edges: (Bt+1,) float64, radians, in [-pi, pi].
        strong: (Br, Bt) float64, density per m^2 of strong ties (integrates to 1 over the disk).
        absent: (Br, Bt) float64, density per m^2 of absent ties.
        padding: value used outside the disk for the mean-1 normalised maps (paper: 1).
        n_strong, n_absent: number of tie samples behind each histogram.
    """

    r_edges: FloatArray
    theta_edges: FloatArray
    strong: FloatArray
    absent: FloatArray
    padding: float = 1.0
    n_strong: int = 0
    n_absent: int = 0

    def __post_init__(self) -> None:
        _set(self, "r_edges", _check("TieModel.r_edges", self.r_edges, (-1,)))
        _set(self, "theta_edges", _check("TieModel.theta_edges", self.theta_edges, (-1,)))
        shp = (len(self.r_edges) - 1, len(self.theta_edges) - 1)
        _set(self, "strong", _check("TieModel.strong", self.strong, shp))
        _set(self, "absent", _check("TieModel.absent", self.absent, shp))

    @property
    def r_max_m(self) -> float:
        return float(self.r_edges[-1])

    def bin_areas(self) -> FloatArray:
        """(Br, Bt) float64 m^2 area of each polar bin."""
        r2 = np.diff(self.r_edges**2)[:, None]
        return 0.5 * r2 * np.diff(self.theta_edges)[None, :]


@dataclass(frozen=True, slots=True)
class Communities:
    """Communities of detections (paper §Communities) and their territories.

    Attributes:
        labels: (M,) int64 in [0, K).
        velocity: (K, 2) float64, m/s, mean velocity of the members (paper Eq. community velocity).
        territory: (K, H, W) float64, phi_k(x); sums to 1 over k in every cell (K = 0: shape (0, H, W)).
        grid: the grid of ``territory``.
    """

    labels: IntArray
    velocity: FloatArray
    territory: FloatArray
    grid: GridSpec

    def __post_init__(self) -> None:
        _set(self, "labels", _check("Communities.labels", self.labels, (-1,), np.int64))
        _set(self, "velocity", _check("Communities.velocity", np.asarray(self.velocity).reshape(-1, 2), (-1, 2)))
        k = len(self.velocity)
        _set(self, "territory", _check("Communities.territory", self.territory, (k, *self.grid.shape)))

    @property
    def k(self) -> int:
        return len(self.velocity)


@dataclass(frozen=True, slots=True)
class OccupancyGrid:
    """q(x) = p(o(x)=1 | Z): probability that a hidden person stands at x (paper Eq. product_p(ties)).

    Attributes:
        grid: the grid.
        q: (H, W) float64 in [0, 1].
    """

    grid: GridSpec
    q: FloatArray

    def __post_init__(self) -> None:
        _set(self, "q", _check("OccupancyGrid.q", self.q, self.grid.shape))


@dataclass(frozen=True, slots=True)
class Hypothesis:
    """One imputed crowd Z^{+(h)}: the virtual agents added to the detections.

    Attributes:
        h: hypothesis index.
        pos: (V, 2) float64, metres, world frame.
        vel: (V, 2) float64, m/s.
        community: (V,) int64 community index of each virtual agent.
        cov: (V, 2, 2) float64, m^2 (identity * sensor variance before any graph refinement).
        error: a score of the hypothesis (lower is better); NaN-free.
    """

    h: int
    pos: FloatArray
    vel: FloatArray
    community: IntArray
    cov: FloatArray
    error: float = 0.0

    def __post_init__(self) -> None:
        v = len(np.asarray(self.pos).reshape(-1, 2))
        _set(self, "pos", _check("Hypothesis.pos", np.asarray(self.pos).reshape(-1, 2), (v, 2)))
        _set(self, "vel", _check("Hypothesis.vel", np.asarray(self.vel).reshape(-1, 2), (v, 2)))
        _set(self, "community", _check("Hypothesis.community", self.community, (v,), np.int64))
        _set(self, "cov", _check("Hypothesis.cov", np.asarray(self.cov).reshape(-1, 2, 2), (v, 2, 2)))

    def __len__(self) -> int:
        return len(self.pos)


@dataclass(frozen=True, slots=True)
class WalkableMap:
    """Where people were ever seen walking in the training split (a scene prior, beyond the paper).

    Attributes:
        grid: a world grid covering the scene.
        mask: (H, W) bool, True = walkable.
    """

    grid: GridSpec
    mask: BoolArray

    def __post_init__(self) -> None:
        _set(self, "mask", _check("WalkableMap.mask", self.mask, self.grid.shape, bool))

    def lookup(self, pos: FloatArray) -> BoolArray:
        """(P,) bool for world points (P, 2); outside the grid counts as not walkable."""
        iy, ix, inside = self.grid.to_index(pos)
        out = np.zeros(len(iy), dtype=bool)
        out[inside] = self.mask[iy[inside], ix[inside]]
        return out


@dataclass(frozen=True, slots=True)
class Calibration:
    """Logistic map from the log tie product L to q: q = sigmoid(a * L + b).

    Attributes:
        a, b: logistic slope and intercept. ``a = 1, b = 0`` with score s = exp(L) gives s / (1 + s).
        label_radius_m: for ``target == "disk"``: q(x) = P(a hidden person within this radius of x).
        target: what q estimates (fitted on the training split):
            ``"kernel"``: the expected hidden-people occupancy at x in the evaluation's kernel units,
            E[sum_p exp(-|x - p|^2 / (4 sigma^2))] clipped to 1; a virtual agent at x lowers the
            expected occupancy MSE exactly when this exceeds 1/2 (see docs/choices.md);
            ``"disk"``: the probability of a hidden person within ``label_radius_m``.
        kernel_sigma_m: the evaluation kernel sigma for ``target == "kernel"``.
        gate_min_density: the imputation gate's threshold, people/m² detected within r_nav
            (:mod:`socialfg.imputation.gate`); 0 = always impute, ``inf`` = never.
        context: coefficients of the context features of a cell in the logit, in the order of
            ``socialfg.imputation.occupancy.CONTEXT_FEATURES``; empty = none (the paper's q).
        draw_min_q: Alg. 1's draw floor chosen with the gate (``imputation.fit_draw_min_q``):
            cells with q at or below it are not drawn; None = the config's
            ``imputation.draw_min_q``.
    """

    a: float = 1.0
    b: float = 0.0
    label_radius_m: float = 0.5
    target: str = "disk"
    kernel_sigma_m: float = 0.5
    gate_min_density: float = 0.0
    context: tuple[float, ...] = ()
    draw_min_q: float | None = None

    def summary(self) -> dict:
        """What a run's JSON records of this calibration (``config.json`` of a ``--ties`` model,
        ``ties.json``, the evaluation's ``summary.json``): every field, a closed gate (``inf``) as
        None so the file stays standard JSON."""
        gate = float(self.gate_min_density)
        return {"a": float(self.a), "b": float(self.b), "context": [float(c) for c in self.context],
                "gate_min_density": gate if np.isfinite(gate) else None,
                "draw_min_q": self.draw_min_q,  # None: the config's imputation.draw_min_q
                "target": self.target, "label_radius_m": float(self.label_radius_m),
                "kernel_sigma_m": float(self.kernel_sigma_m)}


@dataclass(frozen=True, slots=True)
class SocialModel:
    """Everything learned from training data: tie histograms, calibration (with the imputation
    gate), walkable prior, the PCF baseline's target, and where it all came from.

    Attributes:
        ties: the tie histograms.
        calibration: q's logistic map and the gate.
        walkable: the scene's walkable prior (None for a model pooled over recordings).
        pcf: the PCF baseline's :class:`~socialfg.imputation.pcf.PcfModel`, or None.
        provenance: datasets, split, config hash, seed and code version (JSON-serialisable).
        tracker_calibrations: q's map and gate fitted on the beliefs of a tracker that holds
            hidden people itself (``"fg_offline"``: the offline smoother), used by that method
            (:meth:`for_tracker`); a tracker without one uses ``calibration`` (Vanilla-MOT's view).
    """

    ties: TieModel
    calibration: Calibration
    walkable: WalkableMap | None = None
    pcf: object | None = None
    provenance: dict = field(default_factory=dict)
    tracker_calibrations: dict = field(default_factory=dict)

    def calibration_summary(self) -> dict:
        """:meth:`Calibration.summary` of Vanilla-MOT's view, with the tracker views' beside it
        (``"trackers"``, by tracker name; empty when the model has none)."""
        out = self.calibration.summary()
        out["trackers"] = {name: c.summary() for name, c in sorted(self.tracker_calibrations.items())}
        return out

    def for_tracker(self, tracker: str) -> "SocialModel":
        """The model as the method fed by ``tracker`` uses it: that tracker's calibration if fitted."""
        from dataclasses import replace

        calib = self.tracker_calibrations.get(tracker)
        return self if calib is None else replace(self, calibration=calib)

    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` (atomically: temp file then rename)."""
        import json

        p = Path(path)
        arrays = dict(
            r_edges=self.ties.r_edges, theta_edges=self.ties.theta_edges,
            strong=self.ties.strong, absent=self.ties.absent,
            padding=self.ties.padding, n_strong=self.ties.n_strong, n_absent=self.ties.n_absent,
            **_calibration_arrays(self.calibration, ""),
            provenance=np.array(json.dumps(self.provenance, sort_keys=True, default=str)),
        )
        for name, calib in self.tracker_calibrations.items():
            arrays.update(_calibration_arrays(calib, f"{TRACKER_CALIB_SEP}{name}"))
        if self.walkable is not None:
            w = self.walkable
            arrays.update(walk_origin=w.grid.origin, walk_cpm=w.grid.cells_per_m, walk_mask=w.mask)
        if self.pcf is not None:
            c = self.pcf
            arrays.update(pcf_r=c.r, pcf_g=c.g, pcf_stats=np.array([c.density, c.count_mean, c.count_std,
                                                                    c.sigma_m, c.n_frames], dtype=np.float64))
        from socialfg.atomic import atomic_path

        with atomic_path(p, ".npz") as tmp:
            np.savez_compressed(tmp, **arrays)

    @staticmethod
    def load(path: str | Path) -> "SocialModel":
        """Read a model written by :meth:`save`; raises ``DataFormatError`` naming the file."""
        import json
        import zipfile

        try:
            with np.load(path) as z:
                ties = TieModel(z["r_edges"], z["theta_edges"], z["strong"], z["absent"],
                                float(z["padding"]), int(z["n_strong"]), int(z["n_absent"]))
                calibration = _calibration_from(z, "")
                trackers = {k[len("calib" + TRACKER_CALIB_SEP):]: _calibration_from(z, k[len("calib"):])
                            for k in z.files if k.startswith("calib" + TRACKER_CALIB_SEP)}
                walk = None
                if "walk_mask" in z:
                    mask = z["walk_mask"].astype(bool)
                    walk = WalkableMap(GridSpec(z["walk_origin"], float(z["walk_cpm"]), mask.shape), mask)
                pcf = None
                if "pcf_r" in z:
                    from socialfg.imputation.pcf import PcfModel

                    d, cm, cs, sg, nf = (float(v) for v in z["pcf_stats"])
                    pcf = PcfModel(z["pcf_r"], z["pcf_g"], d, cm, cs, sg, int(nf))
                prov = json.loads(str(z["provenance"])) if "provenance" in z else {}
        except KeyError as exc:
            raise DataFormatError(f"{path}: not a socialfg model file (no array {exc} in it)") from exc
        except (zipfile.BadZipFile, EOFError) as exc:
            raise DataFormatError(f"{path}: not a socialfg model file (a truncated or damaged .npz archive)") from exc
        except ValueError as exc:  # np.load's own message would suggest allow_pickle: never for a model
            raise DataFormatError(f"{path}: not a socialfg model file (not an .npz archive made by "
                                  "'socialfg ties')") from exc
        except OSError as exc:
            raise DataFormatError(f"{path}: cannot read the model file ({exc.strerror or exc})") from exc
        return SocialModel(ties, calibration, walk, pcf, prov, trackers)


TRACKER_CALIB_SEP = "__"  # a tracker's calibration arrays in a model file: calib__<tracker>, ...


def _calibration_arrays(c: Calibration, suffix: str) -> dict:
    out = {f"calib{suffix}": np.array([c.a, c.b, c.label_radius_m, c.kernel_sigma_m, c.gate_min_density]),
           f"calib_target{suffix}": np.array(c.target),
           f"calib_context{suffix}": np.asarray(c.context, dtype=np.float64)}
    if c.draw_min_q is not None:  # a model without its own floor writes no array: older readers load it
        out[f"calib_floor{suffix}"] = np.array(float(c.draw_min_q))
    return out


def _calibration_from(z, suffix: str) -> Calibration:
    calib = [float(v) for v in z[f"calib{suffix}"]]
    a, b, rad, sig = calib[:4]
    gate = calib[4] if len(calib) > 4 else 0.0  # files written before the gate
    target = str(z[f"calib_target{suffix}"])
    context = tuple(float(v) for v in z[f"calib_context{suffix}"]) if f"calib_context{suffix}" in z else ()
    floor = float(z[f"calib_floor{suffix}"]) if f"calib_floor{suffix}" in z else None  # files before the fitted floor
    return Calibration(a, b, rad, target, sig, gate, context, floor)
