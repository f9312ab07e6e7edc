"""A simulated 2-D LiDAR: people as leg (or body) circles, walls as segments.

Paper §Implementation Details: "a simulated 360-degree LiDAR with a resolution of 0.5° and working
range of [0.05 m, 8 m] installed at a height of 40 cm" (hence legs, not torsos, are what it sees).
"""
from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from socialfg.config import SensingConfig
from socialfg.types import Obstacles, Scan

log = logging.getLogger(__name__)

GOLDEN_RATIO = (1.0 + 5.0**0.5) / 2.0
WALKING_SPEED_MPS = 1.3  # the speed at which the gait swing reaches ``gait_swing_m``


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
                  t: float, cfg: SensingConfig, rng: np.random.Generator | None = None) -> Scan:
    """Cast the LiDAR's rays against people's circles and the walls; keep each ray's nearest hit.

    A nearest hit closer than ``range_min_m`` or farther than ``range_max_m`` gives no return
    (``inf``, ``hit_agent`` -1). With ``rng``, each return gets Gaussian noise of
    ``range_noise_std_m`` (clipped at ``range_min_m``) and each ray drops out with probability
    ``dropout_prob`` (``inf``, -1); one normal and one uniform draw per ray are always taken, so the
    stream does not depend on the scene. Without ``rng`` the scan is exact.

    Args:
        pose: (3,) float64, x, y metres and theta radians, world frame.
        circles: (C, 3) float64 ``[x, y, r]``, metres, world frame (:func:`body_circles`).
        owner: (C,) int64 agent id of each circle.
        obstacles: static walls (segments, world frame).
        t: seconds, stored on the scan.
        cfg: sensing config.
        rng: optional generator for noise and dropouts.
    Returns:
        Scan with ``angles`` from :func:`scan_angles`, ``ranges`` (R,) metres and ``hit_agent`` (R,).
    """
    pose = np.asarray(pose, dtype=np.float64).reshape(3)
    origin = pose[:2]
    angles = scan_angles(cfg)
    r = len(angles)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    owner = np.asarray(owner, dtype=np.int64).reshape(-1)

    ranges = np.full(r, np.inf)
    hit = np.full(r, -1, dtype=np.int64)
    ray, circle, s = ray_circle_pairs(pose, angles, circles, range_max_m=cfg.range_max_m)
    if len(ray):
        order = np.lexsort((s, ray))  # per ray, nearest crossing first
        ray, circle, s = ray[order], circle[order], s[order]
        first = np.r_[True, ray[1:] != ray[:-1]]
        ranges[ray[first]] = s[first]
        hit[ray[first]] = owner[circle[first]]
    if len(obstacles.segments):
        world = angles + pose[2]
        dirs = np.column_stack([np.cos(world), np.sin(world)])
        wall = ray_segment_hit(origin, dirs, obstacles.segments).min(axis=1)
        closer = wall < ranges
        ranges = np.where(closer, wall, ranges)
        hit = np.where(closer, -1, hit)
    out = (ranges < cfg.range_min_m) | (ranges > cfg.range_max_m)
    ranges = np.where(out, np.inf, ranges)
    hit = np.where(out, -1, hit)

    if rng is not None:
        noise = rng.normal(0.0, 1.0, size=r) * cfg.range_noise_std_m
        drop = rng.random(r) < cfg.dropout_prob
        ranges = np.where(np.isfinite(ranges), np.maximum(ranges + noise, cfg.range_min_m), np.inf)
        ranges = np.where(drop, np.inf, ranges)
        hit = np.where(drop, -1, hit)
    return Scan(t=float(t), pose=pose, angles=angles, ranges=ranges, hit_agent=hit)
