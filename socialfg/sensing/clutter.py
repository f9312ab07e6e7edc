"""Static clutter of a scene: furniture legs, pillars, bins, poles, door frames and glass panes.

A real 2-D LiDAR at 40 cm height sees more than people and straight walls: chair and table legs
(thin circles in rectangles, easily taken for legs), pillars, bins, poles, door frames sticking out
of walls, and glass that returns nothing. The recordings give none of this, so
:func:`clutter_layout` invents a plausible layout, constrained by the one thing the recording does
tell: where people walked. :func:`~socialfg.sensing.lidar.simulate_scan` casts the layout's circles
(as static objects, ``hit_agent`` -1), its segments (as walls) and its glass (blocking, no return).

Choices (no paper specifies a clutter model; each is stated where it is made):

* Only floor that nobody used: no object comes within ``cfg.clutter_clearance_m`` of any recorded
  trajectory point (people never walk through furniture), checked exactly on each object's full
  footprint (a table's whole rectangle, not only its legs).
* Only inside the scene: the trajectories' bounding box grown by :data:`MARGIN_M`, and only on the
  walkers' side of the walls (the straight line from the nearest trajectory point to the object
  crosses no wall), so no object is wasted behind a wall where nobody could see it.
* Density: ``cfg.clutter_per_100m2`` objects per 100 m² of that free floor (estimated from
  :data:`POOL` uniform points), rounded to the nearest integer.
* Near walls and the edges of the walking area: anchor points are drawn with weight
  ``exp(-d / EDGE_SCALE_M)``, ``d`` the distance to the nearest wall or to the clearance boundary,
  as furniture stands along walls and beside walkways rather than in the middle of a hall.
* Glass: a ray that meets a pane first gets no return, and nothing behind the pane is seen. A pane
  at non-normal incidence mirrors the beam away from the sensor; real panes also pass part of it
  (sometimes seeing what is behind) and echo at normal incidence, neither of which is modelled.
  Where the scene has walls, panes lie along them, :data:`GLASS_OFFSET_M` in front on the walkers'
  side: a window that turns that stretch of wall into a gap of no returns, as in real scans.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Final, Mapping

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from socialfg.config import SensingConfig
from socialfg.errors import ShapeError
from socialfg.types import Obstacles, Trajectories

log = logging.getLogger(__name__)

MARGIN_M: Final = 1.0  # scene extent: the trajectories' bounding box grown by this (m)
POOL: Final = 4000  # uniform candidate points: free-area estimate and anchor pool
MAX_OBJECTS: Final = 100_000  # 1 km^2 of floor at the densest realistic clutter; more = an outlier position
EDGE_SCALE_M: Final = 1.0  # anchor weight exp(-d / this): objects prefer walls and walkway edges
MAX_TRIES: Final = 30  # geometry draws per object before it is given up
GAP_M: Final = 0.05  # least gap between two objects' bounding circles, and a free object and a wall (m)
GLASS_OFFSET_M: Final = 0.02  # a pane along a wall stands this far in front of it (m)

#: Share of each kind among the objects. No survey of indoor floors gives these; chosen so that
#: furniture (the hardest for a leg detector) dominates, as in offices, halls and stations.
KINDS: Final[Mapping[str, float]] = MappingProxyType({
    "furniture": 0.35, "door_frame": 0.20, "bin": 0.15, "pillar": 0.10, "pole": 0.10, "glass": 0.10,
})
#: Sizes, metres (uniform in each range). Furniture: sides of the leg rectangle and leg radius.
#: Poles: radius 1-2 cm (stanchions, coat stands). Door frames: stub length out of the wall.
FURNITURE_SIDE_M: Final = (0.4, 1.2)
FURNITURE_LEG_RADIUS_M: Final = (0.015, 0.03)
PILLAR_RADIUS_M: Final = (0.15, 0.4)
BIN_RADIUS_M: Final = (0.12, 0.25)
POLE_RADIUS_M: Final = (0.01, 0.02)
DOOR_FRAME_M: Final = (0.1, 0.3)
GLASS_LENGTH_M: Final = (0.5, 2.0)
_ON_WALLS: Final = frozenset({"door_frame"})  # kinds that need a wall (glass stands free without)


@dataclass(frozen=True, slots=True)
class ClutterLayout:
    """Static clutter of one scene, world frame, metres.

    Attributes:
        circles: (K, 3) ``[x, y, r]``: furniture legs, pillars, bins, poles.
        segments: (S, 4) ``[x1, y1, x2, y2]``: door frames and wall corners (opaque, like walls).
        glass: (G, 4) ``[x1, y1, x2, y2]``: panes that return nothing and hide what is behind.
        kinds: the kind of each placed object (keys of :data:`KINDS`), for reporting.
    """

    circles: NDArray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: NDArray = field(default_factory=lambda: np.zeros((0, 4)))
    glass: NDArray = field(default_factory=lambda: np.zeros((0, 4)))
    kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name, cols in (("circles", 3), ("segments", 4), ("glass", 4)):
            a = np.ascontiguousarray(np.asarray(getattr(self, name), dtype=np.float64).reshape(-1, cols))
            if not np.all(np.isfinite(a)):
                raise ShapeError(f"ClutterLayout.{name}: contains NaN or inf")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if np.any(self.circles[:, 2] <= 0.0):
            raise ShapeError("ClutterLayout.circles: radii must be > 0")

    def segment_pairs(self) -> NDArray:
        """(S, 2, 2) the opaque segments as end-point pairs (the layout of ``Obstacles.segments``)."""
        return self.segments.reshape(-1, 2, 2)

    def glass_pairs(self) -> NDArray:
        """(G, 2, 2) the glass panes as end-point pairs."""
        return self.glass.reshape(-1, 2, 2)


@dataclass(frozen=True, slots=True)
class _Object:
    """One candidate object: what the LiDAR sees, and the footprint its clearance is checked on.

    ``box = (cx, cy, half_w, half_h, angle)``: the footprint rectangle (``half_h`` 0 for a
    segment); ``disc = (cx, cy, r)`` instead for round objects. ``bound = (cx, cy, R)`` encloses it.
    """

    kind: str
    circles: NDArray
    segments: NDArray
    glass: NDArray
    bound: tuple[float, float, float]
    box: tuple[float, float, float, float, float] | None = None
    disc: tuple[float, float, float] | None = None
    on_wall: bool = False


def _point_segment_distance(p: NDArray, a: NDArray, b: NDArray) -> NDArray:
    """(N,) distance from points ``p`` (N, 2) to the segment ``a``-``b`` (metres)."""
    e = b - a
    ee = float(e @ e)
    lam = np.clip(((p - a) @ e) / ee, 0.0, 1.0) if ee > 0 else np.zeros(len(p))
    return np.hypot(*(p - a - lam[:, None] * e).T)


def _wall_distance(p: NDArray, walls: NDArray) -> NDArray:
    """(N,) distance from points (N, 2) to the nearest wall (``inf`` without walls)."""
    d = np.full(len(p), np.inf)
    for a, b in walls:
        d = np.minimum(d, _point_segment_distance(p, a, b))
    return d


def _crosses_wall(p: NDArray, q: NDArray, walls: NDArray) -> NDArray:
    """(N,) whether the segment ``p[i]``-``q[i]`` properly crosses any wall (touching does not count)."""
    out = np.zeros(len(p), dtype=bool)

    def cross(u: NDArray, v: NDArray) -> NDArray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    for a, b in walls:
        d1, d2 = cross(b - a, p - a), cross(b - a, q - a)
        d3, d4 = cross(q - p, a - p), cross(q - p, b - p)
        out |= (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    return out


def _footprint_distance(points: NDArray, obj: _Object) -> NDArray:
    """(N,) distance from points to the object's footprint (0 inside it)."""
    if obj.disc is not None:
        cx, cy, r = obj.disc
        return np.maximum(np.hypot(points[:, 0] - cx, points[:, 1] - cy) - r, 0.0)
    cx, cy, hw, hh, ang = obj.box
    c, s = np.cos(ang), np.sin(ang)
    dx, dy = points[:, 0] - cx, points[:, 1] - cy
    u, v = np.abs(c * dx + s * dy), np.abs(-s * dx + c * dy)
    return np.hypot(np.maximum(u - hw, 0.0), np.maximum(v - hh, 0.0))


def _circle_object(kind: str, centre: NDArray, radius_range: tuple[float, float],
                   rng: np.random.Generator) -> _Object:
    r = float(rng.uniform(*radius_range))
    cx, cy = float(centre[0]), float(centre[1])
    return _Object(kind, np.array([[cx, cy, r]]), np.zeros((0, 4)), np.zeros((0, 4)),
                   bound=(cx, cy, r), disc=(cx, cy, r))


def _furniture(centre: NDArray, angle: float, rng: np.random.Generator) -> _Object:
    """A table or chair: four leg circles at the corners of an a x b rectangle (legs inset by r)."""
    a, b = rng.uniform(*FURNITURE_SIDE_M, size=2)
    r = float(rng.uniform(*FURNITURE_LEG_RADIUS_M))
    c, s = np.cos(angle), np.sin(angle)
    local = np.array([[sx * (a / 2 - r), sy * (b / 2 - r)] for sx in (-1, 1) for sy in (-1, 1)])
    legs = centre + local @ np.array([[c, s], [-s, c]])
    cx, cy = float(centre[0]), float(centre[1])
    return _Object("furniture", np.column_stack([legs, np.full(4, r)]), np.zeros((0, 4)), np.zeros((0, 4)),
                   bound=(cx, cy, 0.5 * float(np.hypot(a, b))), box=(cx, cy, a / 2, b / 2, angle))


def _segment_object(kind: str, p: NDArray, q: NDArray, *, glass: bool, on_wall: bool) -> _Object:
    mid = 0.5 * (p + q)
    half = 0.5 * float(np.hypot(*(q - p)))
    ang = float(np.arctan2(q[1] - p[1], q[0] - p[0]))
    seg = np.array([[p[0], p[1], q[0], q[1]]])
    empty = np.zeros((0, 4))
    return _Object(kind, np.zeros((0, 3)), empty if glass else seg, seg if glass else empty,
                   bound=(float(mid[0]), float(mid[1]), half), box=(float(mid[0]), float(mid[1]), half, 0.0, ang),
                   on_wall=on_wall)


def _on_wall(walls: NDArray, tree: cKDTree, pts: NDArray, rng: np.random.Generator,
             length: float) -> tuple[NDArray, NDArray, NDArray]:
    """A point on a wall (wall drawn by length), the wall's unit direction and its walkers' side normal."""
    lengths = np.hypot(*(walls[:, 1] - walls[:, 0]).T)
    w = walls[rng.choice(len(walls), p=lengths / lengths.sum())]
    e = w[1] - w[0]
    n_e = float(np.hypot(*e))
    u = e / n_e
    lam = float(rng.uniform(0.0, max(n_e - length, 0.0))) / n_e
    base = w[0] + lam * e
    normal = np.array([-u[1], u[0]])
    _, k = tree.query(base)
    if float((pts[k] - base) @ normal) < 0.0:  # face the nearest walker
        normal = -normal
    return base, u, normal


def _draw(kind: str, anchors: NDArray, weights: NDArray, walls: NDArray, tree: cKDTree, pts: NDArray,
          rng: np.random.Generator) -> _Object:
    """One geometry draw of an object of ``kind`` (not yet checked)."""
    if kind == "door_frame":
        length = float(rng.uniform(*DOOR_FRAME_M))
        base, _, normal = _on_wall(walls, tree, pts, rng, 0.0)
        return _segment_object(kind, base, base + length * normal, glass=False, on_wall=True)
    if kind == "glass" and len(walls):
        length = float(rng.uniform(*GLASS_LENGTH_M))
        base, u, normal = _on_wall(walls, tree, pts, rng, length)
        p = base + GLASS_OFFSET_M * normal
        return _segment_object(kind, p, p + length * u, glass=True, on_wall=True)
    centre = anchors[rng.choice(len(anchors), p=weights)]
    if kind == "glass":
        length = float(rng.uniform(*GLASS_LENGTH_M))
        ang = float(rng.uniform(0.0, np.pi))
        d = 0.5 * length * np.array([np.cos(ang), np.sin(ang)])
        return _segment_object(kind, centre - d, centre + d, glass=True, on_wall=False)
    if kind == "furniture":
        # Aligned with the nearest wall when there is one (furniture stands square to walls).
        if len(walls):
            near = walls[int(np.argmin([_point_segment_distance(centre[None], a, b)[0] for a, b in walls]))]
            angle = float(np.arctan2(*(near[1] - near[0])[::-1]))
        else:
            angle = float(rng.uniform(0.0, np.pi))
        return _furniture(centre, angle, rng)
    radius = {"pillar": PILLAR_RADIUS_M, "bin": BIN_RADIUS_M, "pole": POLE_RADIUS_M}[kind]
    return _circle_object(kind, centre, radius, rng)


def _acceptable(obj: _Object, placed: list[_Object], *, tree: cKDTree, pts: NDArray, walls: NDArray,
                lo: NDArray, hi: NDArray, clearance: float) -> bool:
    """Inside the extent, clear of every trajectory point, of walls (free objects) and of other objects."""
    cx, cy, rad = obj.bound
    if not (lo[0] + rad <= cx <= hi[0] - rad and lo[1] + rad <= cy <= hi[1] - rad):
        return False
    near = tree.query_ball_point([cx, cy], rad + clearance)
    if near and np.min(_footprint_distance(pts[near], obj)) < clearance:
        return False
    if len(walls):
        centre = np.array([[cx, cy]])
        _, k = tree.query(centre[0])
        if _crosses_wall(pts[k][None], centre, walls)[0]:
            return False  # behind a wall, seen by no walker
        if not obj.on_wall and _wall_distance(centre, walls)[0] < rad + GAP_M:
            return False
    return all(np.hypot(cx - o.bound[0], cy - o.bound[1]) >= rad + o.bound[2] + GAP_M for o in placed)


def clutter_layout(traj: Trajectories, obstacles: Obstacles, *, cfg: SensingConfig,
                   rng: np.random.Generator) -> ClutterLayout:
    """Place static clutter where nobody of ``traj`` walked (see the module docstring for choices).

    Objects are drawn one by one: a kind by :data:`KINDS` (door frames only where the scene has
    walls), then up to :data:`MAX_TRIES` geometries until one is acceptable (inside the extent,
    on the walkers' side of the walls, ``cfg.clutter_clearance_m`` from every trajectory point,
    :data:`GAP_M` from walls and other objects); an object without an acceptable geometry is
    given up (logged).

    Args:
        traj: the whole trajectory table (every row counts, the robot's too).
        obstacles: the scene's walls.
        cfg: ``clutter_per_100m2`` (0 = empty layout) and ``clutter_clearance_m``.
        rng: every random choice.
    Returns:
        The layout (empty when the density is 0 or the table is empty).
    """
    if cfg.clutter_per_100m2 <= 0.0 or len(traj) == 0:
        return ClutterLayout()
    pts = np.asarray(traj.pos, dtype=np.float64)
    walls = np.asarray(obstacles.segments, dtype=np.float64).reshape(-1, 2, 2)
    tree = cKDTree(pts)
    lo, hi = pts.min(axis=0) - MARGIN_M, pts.max(axis=0) + MARGIN_M
    clearance = cfg.clutter_clearance_m

    # 1. Free floor: pool points clear of people and on the walkers' side of the walls.
    pool = rng.uniform(lo, hi, size=(POOL, 2))
    d_people, nearest = tree.query(pool)
    free = d_people >= clearance
    if len(walls):
        free &= ~_crosses_wall(pts[nearest], pool, walls)
    area = float(np.prod(hi - lo)) * float(free.mean())
    n_objects = int(np.rint(cfg.clutter_per_100m2 * area / 100.0))
    if n_objects > MAX_OBJECTS:  # 1 km^2 of furnished floor: an outlier position stretched the extent
        from socialfg.errors import InputError

        raise InputError(f"clutter_layout: the trajectories span {hi[0] - lo[0]:.4g} m x {hi[1] - lo[1]:.4g} m, "
                         f"{n_objects} clutter objects at {cfg.clutter_per_100m2:g} per 100 m^2 (more than "
                         f"{MAX_OBJECTS}); is a position an outlier?")
    if n_objects == 0 or not free.any():
        return ClutterLayout()

    # 2. Anchors weighted towards walls and walkway edges.
    anchors = pool[free]
    d_edge = np.minimum(d_people[free] - clearance, _wall_distance(anchors, walls))
    weights = np.exp(-d_edge / EDGE_SCALE_M)
    weights /= weights.sum()

    # 3. Objects one by one.
    names = [k for k in KINDS if len(walls) or k not in _ON_WALLS]
    probs = np.array([KINDS[k] for k in names])
    probs /= probs.sum()
    placed: list[_Object] = []
    for _ in range(n_objects):
        kind = names[int(rng.choice(len(names), p=probs))]
        for _try in range(MAX_TRIES):
            obj = _draw(kind, anchors, weights, walls, tree, pts, rng)
            if _acceptable(obj, placed, tree=tree, pts=pts, walls=walls, lo=lo, hi=hi, clearance=clearance):
                placed.append(obj)
                break
    if len(placed) < n_objects:
        log.info("clutter: placed %d of %d objects (%.1f m^2 free floor)", len(placed), n_objects, area)

    def stack(attr: str, cols: int) -> NDArray:
        parts = [getattr(o, attr) for o in placed]
        return np.concatenate(parts) if parts else np.zeros((0, cols))

    return ClutterLayout(circles=stack("circles", 3), segments=stack("segments", 4), glass=stack("glass", 4),
                         kinds=tuple(o.kind for o in placed))
