"""A simulated 2-D LiDAR: people as leg (or body) circles, walls as segments.

Paper §Implementation Details: "a simulated 360-degree LiDAR with a resolution of 0.5° and working
range of [0.05 m, 8 m] installed at a height of 40 cm" (hence legs, not torsos, are what it sees).
"""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.sensing.clutter import ClutterLayout
from socialfg.types import Obstacles, Scan

log = logging.getLogger(__name__)

GOLDEN_RATIO = (1.0 + 5.0**0.5) / 2.0
WALKING_SPEED_MPS = 1.3  # the speed at which the gait swing reaches ``gait_swing_m``
#: A depth step of at least this between neighbouring rays is an edge where pixels may mix (m):
#: several times the ~1 cm range noise, so noise on a flat surface is not taken for an edge.
MIXED_PIXEL_MIN_JUMP_M = 0.05


def scan_angles(cfg: SensingConfig) -> NDArray:
    """Ray directions of one scan, robot frame.

    Choice: ``n_rays`` rays spaced ``fov / n_rays`` apart starting at ``-fov / 2``. For the paper's
    360° LiDAR (720 rays, 0.5°) this is ``[-pi, pi)`` with ray ``n_rays // 2`` pointing straight ahead;
    like a ROS ``LaserScan`` the first ray is at ``-pi`` (the same direction as ``+pi``).

    Returns:
        (R,) float64, radians, robot frame (0 = forward, counter-clockwise).
    """
    fov = np.deg2rad(cfg.fov_deg)
    return -0.5 * fov + np.arange(cfg.n_rays) * (fov / cfg.n_rays)


def gait_phase(agent_id: NDArray) -> NDArray:
    """Deterministic per-agent gait phase: ``id * golden ratio`` mod 2 pi (well spread, no RNG)."""
    return np.mod(np.asarray(agent_id, dtype=np.float64) * GOLDEN_RATIO, 1.0) * (2.0 * np.pi)


def body_circles(pos: NDArray, vel: NDArray, heading: NDArray, agent_id: NDArray, t: float, *,
                 cfg: SensingConfig) -> tuple[NDArray, NDArray]:
    r"""The circles a 40 cm-high LiDAR sees for each person.

    ``cfg.body_model == "legs"``: two leg circles of radius ``leg_radius_m``, centred
    :math:`\pm` ``leg_separation_m / 2`` across the heading, each swung fore-aft by
    :math:`\pm a \sin(2\pi f t + \phi_i)` in antiphase, with :math:`a = ` ``gait_swing_m``
    :math:`\cdot \min(|v| / 1.3, 1)` and :math:`f = ` ``gait_step_hz_per_mps`` :math:`\cdot |v|`.
    ``"body"``: one circle of radius ``body_radius_m`` at the position.

    Choice: the paper (CrowdBot simulator) animates legs; we need only a plausible, stateless swing.
    The phase :math:`\phi_i` comes from :func:`gait_phase`; the swing is evaluated at the absolute
    time ``t``, so it needs no state but may jump when the speed changes (harmless for occlusion).

    Args:
        pos: (P, 2) float64, metres, world frame.
        vel: (P, 2) float64, m/s, world frame.
        heading: (P,) float64, radians, world frame.
        agent_id: (P,) int64.
        t: seconds.
        cfg: sensing config.
    Returns:
        circles: (C, 3) float64 ``[x, y, r]``, metres, world frame; C = 2P (legs: left then right
            leg of each person in turn) or P (body).
        owner: (C,) int64 agent id of each circle.
    """
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    aid = np.asarray(agent_id, dtype=np.int64).reshape(-1)
    p = len(pos)
    if cfg.body_model == "body":
        circles = np.column_stack([pos, np.full(p, cfg.body_radius_m)])
        return circles, aid.copy()
    speed = np.hypot(vel[:, 0], vel[:, 1])
    amp = cfg.gait_swing_m * np.minimum(speed / WALKING_SPEED_MPS, 1.0)
    swing = amp * np.sin(2.0 * np.pi * cfg.gait_step_hz_per_mps * speed * t + gait_phase(aid))
    fwd = np.column_stack([np.cos(heading), np.sin(heading)])
    left = np.column_stack([-fwd[:, 1], fwd[:, 0]])
    half = 0.5 * cfg.leg_separation_m
    c_left = pos + half * left + swing[:, None] * fwd
    c_right = pos - half * left - swing[:, None] * fwd
    centres = np.stack([c_left, c_right], axis=1).reshape(-1, 2)
    circles = np.column_stack([centres, np.full(2 * p, cfg.leg_radius_m)])
    return circles, np.repeat(aid, 2)


def ray_layout(angles: NDArray) -> tuple[float, float, bool]:
    """First angle, step and whether the fan closes a full turn (evenly spaced, robot frame, rad)."""
    r = len(angles)
    step = float((angles[-1] - angles[0]) / (r - 1)) if r > 1 else 2.0 * np.pi
    return float(angles[0]), step, abs(step * r - 2.0 * np.pi) < 1e-9 * r


def ray_circle_pairs(pose: NDArray, angles: NDArray, circles: NDArray, *,
                     range_max_m: float) -> tuple[NDArray, NDArray, NDArray]:
    r"""Every (ray, circle) crossing of an evenly spaced ray fan, with the entry distance.

    For a ray :math:`o + s u` and a circle :math:`(c, r)`: :math:`b = (c - o) \cdot u`,
    :math:`\Delta = b^2 - |c - o|^2 + r^2`; the ray enters at :math:`s = b - \sqrt{\Delta}` when
    :math:`\Delta \ge 0` and :math:`s \ge 0`. Only the rays within the circle's angular
    half-width :math:`\arcsin(r / |c - o|)` (plus one ray each side) are tested, so the cost grows
    with the number of crossings, not rays x circles. Circles wholly beyond ``range_max_m`` are
    skipped; a circle containing the origin is never hit (the sensor cannot stand inside a leg).

    Args:
        pose: (3,) x, y metres, theta radians, world frame.
        angles: (R,) evenly spaced ray angles, radians, robot frame (:func:`scan_angles`).
        circles: (C, 3) ``[x, y, r]``, metres, world frame.
        range_max_m: metres.
    Returns:
        ray: (X,) int64 ray index; circle: (X,) int64 circle index; s: (X,) float64 metres.
    """
    a0, step, _ = ray_layout(angles)
    n_rays = len(angles)
    d = circles[:, :2] - pose[None, :2]
    dist = np.hypot(d[:, 0], d[:, 1])
    rad = circles[:, 2]
    cand = np.flatnonzero((dist > rad) & (dist - rad <= range_max_m))
    empty = np.zeros(0, dtype=np.int64)
    if len(cand) == 0:
        return empty, empty, np.zeros(0)
    half = np.arcsin(rad[cand] / dist[cand])
    bearing = np.arctan2(d[cand, 1], d[cand, 0]) - pose[2] - a0
    bearing = np.mod(bearing, 2.0 * np.pi)  # in [0, 2 pi) from the first ray
    # Candidates around the bearing and one turn below and above it, so circles straddling the
    # first ray reach rays 0, 1, ... (bearing just under 2 pi) and the last rays (bearing just over
    # 0); indices outside the fan are dropped.
    bearing = np.concatenate([bearing, bearing - 2.0 * np.pi, bearing + 2.0 * np.pi])
    half = np.concatenate([half, half, half])
    cand = np.concatenate([cand, cand, cand])
    lo = np.maximum(np.floor((bearing - half) / step).astype(np.int64), 0)
    hi = np.minimum(np.ceil((bearing + half) / step).astype(np.int64), n_rays - 1)
    count = np.maximum(hi - lo + 1, 0)
    circle = np.repeat(cand, count)
    first = np.repeat(np.cumsum(count) - count, count)
    ray = np.repeat(lo, count) + np.arange(len(circle)) - first
    world = angles[ray] + pose[2]
    dc = d[circle]
    b = np.cos(world) * dc[:, 0] + np.sin(world) * dc[:, 1]
    disc = b * b - (dist[circle] ** 2 - rad[circle] ** 2)
    hit = (disc >= 0.0) & (b >= 0.0)
    s = b[hit] - np.sqrt(disc[hit])
    return ray[hit], circle[hit], s


def ray_segment_hit(origin: NDArray, directions: NDArray, segments: NDArray) -> NDArray:
    r"""Distance along each ray to each segment (``inf`` = miss).

    With :math:`w = p - o`, :math:`e = q - p` and the 2-D cross product :math:`\times`:
    :math:`s = (w \times e) / (u \times e)`, :math:`\lambda = (w \times u) / (u \times e)`; a hit
    needs :math:`s \ge 0` and :math:`0 \le \lambda \le 1`. Parallel rays never hit.

    Args:
        origin: (2,) metres, world frame.
        directions: (R, 2) unit vectors, world frame.
        segments: (S, 2, 2) metres, world frame.
    Returns:
        (R, S) float64, metres.
    """
    w = segments[:, 0, :] - origin[None, :]  # (S, 2)
    e = segments[:, 1, :] - segments[:, 0, :]  # (S, 2)
    ux, uy = directions[:, 0:1], directions[:, 1:2]  # (R, 1)
    denom = ux * e[None, :, 1] - uy * e[None, :, 0]  # (R, S)
    w_x_e = w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]  # (S,)
    w_x_u = w[None, :, 0] * uy - w[None, :, 1] * ux  # (R, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = w_x_e[None, :] / denom
        lam = w_x_u / denom
    ok = (denom != 0.0) & (s >= 0.0) & (lam >= 0.0) & (lam <= 1.0)
    return np.where(ok, s, np.inf)


def simulate_scan(pose: NDArray, circles: NDArray, owner: NDArray, obstacles: Obstacles, *,
                  t: float, cfg: SensingConfig, rng: np.random.Generator | None = None,
                  clutter: ClutterLayout | None = None) -> Scan:
    """Cast the LiDAR's rays against people's circles and the walls; keep each ray's nearest hit.

    A nearest hit closer than ``range_min_m`` or farther than ``range_max_m`` gives no return
    (``inf``, ``hit_agent`` -1). With ``rng``, each return gets Gaussian noise of
    ``range_noise_std_m`` (clipped at ``range_min_m``) and each ray drops out with probability
    ``dropout_prob`` (``inf``, -1); one normal and one uniform draw per ray are always taken, so the
    stream does not depend on the scene. Without ``rng`` the scan is exact.

    Realism (each off by its ``SensingConfig`` default, which leaves the scan and the number of
    draws exactly as described above; the extra draws of an option come after those two, and only
    when it is on, again a fixed number per ray):

    * ``clutter``: its circles are cast as static objects (``hit_agent`` -1), its segments as walls;
      a ray whose first crossing is a glass pane gets no return (nor sees what is behind).
    * ``range_noise_per_m``: noise std ``range_noise_std_m + range_noise_per_m * r`` (no extra draw).
    * ``mixed_pixel_prob``: :func:`mixed_pixels` (two uniform draws per ray).
    * ``grazing_dropout_deg`` < 90: :func:`grazing_dropout_prob` (one uniform draw per ray).
    * ``drop_out_of_range``: a noisy reading outside ``[range_min_m, range_max_m]`` is no return
      (a real driver's behaviour) instead of being clipped at ``range_min_m``.
    * ``range_resolution_m`` > 0: readings rounded to that step, as a driver reports them (also
      without ``rng``).

    Args:
        pose: (3,) float64, x, y metres and theta radians, world frame.
        circles: (C, 3) float64 ``[x, y, r]``, metres, world frame (:func:`body_circles`).
        owner: (C,) int64 agent id of each circle.
        obstacles: static walls (segments, world frame).
        t: seconds, stored on the scan.
        cfg: sensing config.
        rng: optional generator for noise and dropouts.
        clutter: optional static clutter (:func:`~socialfg.sensing.clutter.clutter_layout`).
    Returns:
        Scan with ``angles`` from :func:`scan_angles`, ``ranges`` (R,) metres and ``hit_agent`` (R,).
    """
    pose = np.asarray(pose, dtype=np.float64).reshape(3)
    origin = pose[:2]
    angles = scan_angles(cfg)
    r = len(angles)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    owner = np.asarray(owner, dtype=np.int64).reshape(-1)
    segments = obstacles.segments
    if clutter is not None:
        circles = np.concatenate([circles, clutter.circles])
        owner = np.concatenate([owner, np.full(len(clutter.circles), -1, dtype=np.int64)])
        segments = np.concatenate([segments, clutter.segment_pairs()])
    grazing = rng is not None and cfg.grazing_dropout_deg < 90.0
    mixing = rng is not None and cfg.mixed_pixel_prob > 0.0
    cos_inc = np.ones(r)  # cosine of the incidence angle at each ray's hit (grazing dropouts only)
    surface = np.full(r, -1, dtype=np.int64)  # what each ray hit: circle c, segment C + k (mixed pixels only)

    ranges = np.full(r, np.inf)
    hit = np.full(r, -1, dtype=np.int64)
    ray, circle, s = ray_circle_pairs(pose, angles, circles, range_max_m=cfg.range_max_m)
    if len(ray):
        order = np.lexsort((s, ray))  # per ray, nearest crossing first
        ray, circle, s = ray[order], circle[order], s[order]
        first = np.r_[True, ray[1:] != ray[:-1]]
        ranges[ray[first]] = s[first]
        hit[ray[first]] = owner[circle[first]]
        surface[ray[first]] = circle[first]
        if grazing:
            rf, cf = ray[first], circle[first]
            u = np.column_stack([np.cos(angles[rf] + pose[2]), np.sin(angles[rf] + pose[2])])
            normal = (origin + s[first][:, None] * u - circles[cf, :2]) / circles[cf, 2:3]
            cos_inc[rf] = np.abs(np.sum(normal * u, axis=1))
    if len(segments) or (clutter is not None and len(clutter.glass)):
        world = angles + pose[2]
        dirs = np.column_stack([np.cos(world), np.sin(world)])
    if len(segments):
        dist = ray_segment_hit(origin, dirs, segments)
        wall = dist.min(axis=1)
        closer = wall < ranges
        ranges = np.where(closer, wall, ranges)
        hit = np.where(closer, -1, hit)
        if grazing or mixing:
            k = np.argmin(dist, axis=1)
            surface = np.where(closer, len(circles) + k, surface)
        if grazing:
            e = segments[:, 1] - segments[:, 0]
            e = e / np.hypot(e[:, 0], e[:, 1])[:, None]
            cos_seg = np.abs(dirs[:, 0] * e[k, 1] - dirs[:, 1] * e[k, 0])  # |u x e| = cos(incidence)
            cos_inc = np.where(closer, cos_seg, cos_inc)
    if clutter is not None and len(clutter.glass):
        pane = ray_segment_hit(origin, dirs, clutter.glass_pairs()).min(axis=1)
        blocked = pane < ranges
        ranges = np.where(blocked, np.inf, ranges)
        hit = np.where(blocked, -1, hit)
    out = (ranges < cfg.range_min_m) | (ranges > cfg.range_max_m)
    ranges = np.where(out, np.inf, ranges)
    hit = np.where(out, -1, hit)

    if rng is not None:
        z = rng.normal(0.0, 1.0, size=r)
        drop = rng.random(r) < cfg.dropout_prob
        if mixing:
            mix_u, mix_w = rng.random(r), rng.random(r)
            closed = ray_layout(angles)[2]
            ranges = mixed_pixels(ranges, surface, mix_u < cfg.mixed_pixel_prob, mix_w, closed=closed)
        if grazing:
            drop |= rng.random(r) < grazing_dropout_prob(cos_inc, cfg.grazing_dropout_deg)
        if cfg.range_noise_per_m > 0.0:
            noise = z * (cfg.range_noise_std_m + cfg.range_noise_per_m * np.where(np.isfinite(ranges), ranges, 0.0))
        else:
            noise = z * cfg.range_noise_std_m
        if cfg.drop_out_of_range:
            noisy = ranges + noise
            valid = np.isfinite(ranges) & (noisy >= cfg.range_min_m) & (noisy <= cfg.range_max_m)
            ranges = np.where(valid, noisy, np.inf)
            hit = np.where(valid, hit, -1)
        else:
            ranges = np.where(np.isfinite(ranges), np.maximum(ranges + noise, cfg.range_min_m), np.inf)
        ranges = np.where(drop, np.inf, ranges)
        hit = np.where(drop, -1, hit)
    if cfg.range_resolution_m > 0.0:
        ranges = np.where(np.isfinite(ranges), np.round(ranges / cfg.range_resolution_m) * cfg.range_resolution_m,
                          np.inf)
    return Scan(t=float(t), pose=pose, angles=angles, ranges=ranges, hit_agent=hit)


def mixed_pixels(ranges: NDArray, surface: NDArray, event: NDArray, weight: NDArray, *, closed: bool) -> NDArray:
    r"""Mixed pixels (veiling) at depth edges: the background ray beside an edge returns in between.

    A beam has a footprint; where it straddles a depth edge the echoes of the near (foreground) and
    far (background) surface merge, and the driver reports a range between them. Choice: the ray
    that changes is the *background* one next to the edge (its footprint clips the foreground
    object), so the object keeps its points and a stray point trails behind its edge, the artefact
    ROS's ``ScanShadowsFilter`` removes. A ray is at an edge when a neighbour hit another surface
    (the simulator knows which: so an oblique wall, whose neighbouring ranges also differ, is no
    edge) at least :data:`MIXED_PIXEL_MIN_JUMP_M` nearer; with two such neighbours the nearer is
    the foreground.
    Where the ``event`` flag is set the range becomes :math:`r_f + w (r_b - r_f)`. Rays without a
    return, or beside one, never mix (an echo cannot merge with nothing).

    Args:
        ranges: (R,) metres, ``inf`` = no return (exact ranges, before noise).
        surface: (R,) int64 id of the surface each ray hit (any ids; equal = same surface).
        event: (R,) bool, whether an edge ray mixes (drawn with ``mixed_pixel_prob``).
        weight: (R,) in [0, 1], the mixing weight ``w`` of each ray.
        closed: the fan closes a full turn (the first and last ray are neighbours).
    Returns:
        (R,) metres.
    """
    if closed:
        left, right = np.roll(ranges, 1), np.roll(ranges, -1)
        s_left, s_right = np.roll(surface, 1), np.roll(surface, -1)
    else:
        left, right = np.r_[np.inf, ranges[:-1]], np.r_[ranges[1:], np.inf]
        s_left, s_right = np.r_[-1, surface[:-1]], np.r_[surface[1:], -1]
    # A neighbour on the same surface is no foreground.
    left = np.where(s_left == surface, np.inf, left)
    right = np.where(s_right == surface, np.inf, right)
    fg = np.minimum(left, right)
    edge = np.isfinite(ranges) & (fg <= ranges - MIXED_PIXEL_MIN_JUMP_M) & event
    with np.errstate(invalid="ignore"):  # inf - inf where nothing returned; masked by ``edge``
        return np.where(edge, fg + weight * (ranges - fg), ranges)


def grazing_dropout_prob(cos_incidence: NDArray, grazing_deg: float) -> NDArray:
    r"""Probability that a return is lost at incidence angle :math:`lpha` (0 = head-on).

    :math:`p = \max(0, 1 - \coslpha / \coslpha_g)`: 0 up to :math:`lpha_g` = ``grazing_deg``,
    1 at 90°. Choice: a diffuse (Lambertian) surface echoes power :math:`\propto \coslpha`; if
    the echo power at which a return is still detected is spread uniformly over the surfaces of a
    scene, up to the power at :math:`lpha_g`, the chance of losing a return is this ramp.
    ``grazing_deg >= 90`` gives 0 everywhere.

    Args:
        cos_incidence: (R,) :math:`|\coslpha|` of each ray's hit (1 where nothing was hit).
        grazing_deg: degrees.
    Returns:
        (R,) probabilities in [0, 1].
    """
    if grazing_deg >= 90.0:
        return np.zeros_like(np.asarray(cos_incidence, dtype=np.float64))
    c_g = np.cos(np.deg2rad(grazing_deg))
    return np.clip(1.0 - np.asarray(cos_incidence, dtype=np.float64) / c_g, 0.0, 1.0)
