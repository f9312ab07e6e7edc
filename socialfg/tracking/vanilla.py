r"""Vanilla-MOT: the paper's tracker, a constant-acceleration Kalman filter per person.

Paper §Implementation Details: "We couple the detector to a Const-Acceleration Kalman-Filter to
track multiple targets". The paper gives no more; this module composes the parts of
:mod:`socialfg.tracking` into a standard tracking-by-detection loop (see :mod:`.base`):
:func:`.kalman.predict`, :func:`.association.associate` (Hungarian, gated), :func:`.kalman.update`,
then track management. All tracks live in stacked numpy arrays (no object per track).

Track life cycle (Choices, the paper is silent):

- **birth**: every detection left unmatched starts a *tentative* track at its position with zero
  velocity and acceleration, position variance :math:`\sigma_z^2` (``meas_noise_std_m``), velocity
  variance ``init_vel_std_mps``:math:`^2` and acceleration variance
  :data:`INIT_ACCEL_STD_MPS2`:math:`^2`. The detector's own velocity is ignored: the geometric
  and learned detectors do not measure one.
- **confirmation**: a tentative track with ``birth_hits`` hits (its birth counts as one) within
  ``birth_window`` frames of its birth (birth frame included) becomes *confirmed*; it is deleted
  as soon as it can no longer reach ``birth_hits`` in its window. Ids are handed out at
  confirmation, from 1 upwards, so the published ids are unique, increasing in order of
  confirmation and never reused (1-based like MOTChallenge's).
- **motion confirmation** (``confirm_motion_m`` > 0, for real scans with furniture legs): a track
  must also have moved: its filtered position, after a matched update, at least
  ``confirm_motion_m`` from its birth position (the largest such distance so far counts, so the
  condition latches). Choice: the filtered position, not the raw detections: the Kalman gain
  damps the jitter of a detector on furniture (pair midpoint one scan, lone leg the next) while a
  walker's steady motion passes. Measured on the four ``leg_tracker`` bags at 0.5 m without a
  static map (script ``experiments/real_background.py``): raw displacement published 3.16 tracks
  per scan on positive_3 against 2.21 filtered (the other bags within 0.1), for a person track
  recall within 0.01 of the filtered one. A track with its hits
  but not its motion stays tentative: the hits window no longer deletes it, only the coasting
  rules below once it goes unmatched, so someone who stands still and then walks is confirmed
  when they walk. With 0 (default) this rule is off and the tracker is the plain one.
- **coasting**: a confirmed track without a detection in this frame is kept on its prediction
  (status ``COASTING``).
- **deletion** of a track with no detection this frame, when (a) its last detection is more than
  ``max_coast_s`` old; or (b) it has spent more than ``max_coast_in_view_s`` (summed over the
  frames since its last detection) with its predicted position in a ``blind.seen_free`` cell -- the
  LiDAR saw free space where the person should be, so they would have been detected; or (c) its
  predicted position leaves the window of ``blind.grid``. (b) and (c) need ``blind``.
- **output**: confirmed tracks only (matched now: ``CONFIRMED``, else ``COASTING``), sorted by id.
  Tentative tracks are internal: downstream stages (ties, imputation) should not see one-frame
  clutter.

Measurement noise: :math:`R = \sigma_z^2 I_2` with :math:`\sigma_z` = ``meas_noise_std_m`` for every
detection. Choice: ``Detections.cov`` is ignored because the detectors' covariances are not
calibrated (the oracle's is its simulated noise, the others' a fixed guess); one tuned value is
more honest. Process noise: spectral density :math:`q` = ``accel_noise_std``:math:`^2` (jerk for
``ca``, acceleration for ``cv``).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from socialfg.config import TrackingConfig
from socialfg.errors import ConfigError, InputError
from socialfg.tracking.association import associate
from socialfg.tracking.kalman import MotionModel, predict, update
from socialfg.types import BlindSpotGrid, Detections, Tracks, TrackStatus

logger = logging.getLogger(__name__)

#: Initial acceleration standard deviation of a new track, m/s² (CA only). Choice: about the
#: largest acceleration of a walking person; should become ``TrackingConfig.init_accel_std_mps2``.
INIT_ACCEL_STD_MPS2 = 1.0
#: Tolerance on the time limits, seconds: 5 frames of 0.1 s sum to 0.5 s up to round-off.
_TIME_EPS_S = 1e-9


class VanillaMOT:
    """Multi-target tracker: Kalman filter per track, Hungarian assignment, birth/coast/delete.

    Satisfies :class:`socialfg.tracking.base.Tracker`. See the module docstring for the choices.

    Args:
        cfg: tracking config (motion model, noises, gate, birth and deletion limits).
    """

    def __init__(self, cfg: TrackingConfig) -> None:
        self.cfg = cfg
        self.model = MotionModel(cfg.motion_model)
        if cfg.gate not in ("mahalanobis", "distance"):
            raise ConfigError(f"tracking.gate: expected 'mahalanobis' or 'distance', found {cfg.gate!r}")
        n = self.model.ndim
        self._R = np.eye(2) * cfg.meas_noise_std_m**2
        self._q = cfg.accel_noise_std**2
        p0 = [cfg.meas_noise_std_m**2] * 2 + [cfg.init_vel_std_mps**2] * 2
        if n == 6:
            p0 += [INIT_ACCEL_STD_MPS2**2] * 2
        self._P0 = np.diag(p0)
        self.reset()

    def reset(self) -> None:
        """Forget every track; the next step starts from scratch and ids restart at 1."""
        n = self.model.ndim
        self._x = np.zeros((0, n))  # (K, n) states
        self._P = np.zeros((0, n, n))  # (K, n, n) covariances
        self._id = np.zeros(0, dtype=np.int64)  # published id, -1 while tentative
        self._hits = np.zeros(0, dtype=np.int64)
        self._born = np.zeros(0, dtype=np.int64)  # frame of birth
        self._birth_pos = np.zeros((0, 2))  # position at birth, metres (motion confirmation)
        self._moved = np.zeros(0)  # largest filtered distance from the birth position so far, metres
        self._last_hit_t = np.zeros(0)  # seconds
        self._in_view_s = np.zeros(0)  # unassigned time spent predicted in seen-free cells
        self._matched = np.zeros(0, dtype=bool)  # has a detection in the current frame
        self._z = np.zeros((0, 2))  # the detection matched in the current frame (NaN if none)
        self._next_id = 1
        self._frame = -1
        self._t: float | None = None

    @property
    def n_tentative(self) -> int:
        """Number of tentative (unpublished) tracks."""
        return int(np.count_nonzero(self._id < 0))

    def _keep(self, keep: np.ndarray) -> None:
        self._x, self._P = self._x[keep], self._P[keep]
        self._id, self._hits, self._born = self._id[keep], self._hits[keep], self._born[keep]
        self._birth_pos, self._moved = self._birth_pos[keep], self._moved[keep]
        self._last_hit_t, self._in_view_s = self._last_hit_t[keep], self._in_view_s[keep]
        self._matched, self._z = self._matched[keep], self._z[keep]

    def step(self, detections: Detections, *, t: float, blind: BlindSpotGrid | None = None) -> Tracks:
        """Advance the tracks to time ``t`` with one scan's detections.

        Args:
            detections: the scan's detections; only ``pos`` (M, 2), metres, world frame, is used.
            t: seconds, finite, not before the previous step's ``t``.
            blind: the scan's visibility map; enables deletion rules (b) and (c).
        Returns:
            The confirmed tracks at ``t`` (``pos``, ``vel``, the (4, 4) covariance of
            (x, y, vx, vy), status, hits, age since the last detection).
        Raises:
            InputError: ``t`` not finite or earlier than the previous step.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"VanillaMOT.step: t must be finite, found {t}")
        if self._t is not None and t < self._t:
            raise InputError(f"VanillaMOT.step: t = {t} s is before the previous step's {self._t} s")
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        self._frame += 1
        cfg = self.cfg
        z = detections.pos

        # 1. predict every track to t
        if len(self._x) and dt > 0:
            self._x, self._P = predict(self._x, self._P, dt, model=self.model, q=self._q)

        # 2. associate (gated Hungarian on the innovation)
        S = self._P[:, :2, :2] + self._R
        pairs, free_t, free_d = associate(self._x[:, :2], S, z, gate=cfg.gate,
                                          gate_chi2=cfg.gate_chi2, gate_distance_m=cfg.gate_distance_m)

        # 3. update the matched tracks
        self._matched = np.zeros(len(self._x), dtype=bool)
        self._z = np.full((len(self._x), 2), np.nan)
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            self._x[i], self._P[i], _, _ = update(self._x[i], self._P[i], z[j], self._R)
            self._matched[i] = True
            self._z[i] = z[j]
            self._hits[i] += 1
            self._last_hit_t[i] = t
            self._in_view_s[i] = 0.0
            self._moved[i] = np.maximum(self._moved[i], np.linalg.norm(self._x[i, :2] - self._birth_pos[i], axis=1))

        # 4. delete: tentative tracks out of chances; unassigned tracks too old, missing in view,
        #    or out of the window. A tentative track that has its hits (it waits for motion) is
        #    left to the coasting rules; without motion confirmation none exists at this point.
        drop = np.zeros(len(self._x), dtype=bool)
        tent = (self._id < 0) & (self._hits < cfg.birth_hits)
        remaining = cfg.birth_window - (self._frame - self._born + 1)
        drop |= tent & (self._hits + remaining < cfg.birth_hits)
        if len(free_t):
            drop[free_t] |= (t - self._last_hit_t[free_t]) > cfg.max_coast_s + _TIME_EPS_S
            if blind is not None:
                iy, ix, inside = blind.grid.to_index(self._x[free_t, :2])
                in_view = np.zeros(len(free_t), dtype=bool)
                in_view[inside] = blind.seen_free[iy[inside], ix[inside]]
                self._in_view_s[free_t[in_view]] += dt
                drop[free_t] |= ~inside
                drop[free_t] |= self._in_view_s[free_t] > cfg.max_coast_in_view_s + _TIME_EPS_S
        if drop.any():
            self._keep(~drop)

        # 5. birth a tentative track per unmatched detection
        nb = len(free_d)
        if nb:
            n = self.model.ndim
            xb = np.zeros((nb, n))
            xb[:, :2] = z[free_d]
            self._x = np.concatenate([self._x, xb])
            self._P = np.concatenate([self._P, np.broadcast_to(self._P0, (nb, n, n))])
            self._id = np.concatenate([self._id, np.full(nb, -1, dtype=np.int64)])
            self._hits = np.concatenate([self._hits, np.ones(nb, dtype=np.int64)])
            self._born = np.concatenate([self._born, np.full(nb, self._frame, dtype=np.int64)])
            self._birth_pos = np.concatenate([self._birth_pos, z[free_d]])
            self._moved = np.concatenate([self._moved, np.zeros(nb)])
            self._last_hit_t = np.concatenate([self._last_hit_t, np.full(nb, t)])
            self._in_view_s = np.concatenate([self._in_view_s, np.zeros(nb)])
            self._matched = np.concatenate([self._matched, np.ones(nb, dtype=bool)])
            self._z = np.concatenate([self._z, z[free_d]])

        # 6. confirm tentative tracks with enough hits (and motion); ids in order of confirmation
        ready = (self._id < 0) & (self._hits >= cfg.birth_hits)
        if cfg.confirm_motion_m > 0:
            ready &= self._moved >= cfg.confirm_motion_m
        new = np.flatnonzero(ready)
        if len(new):
            self._id[new] = np.arange(self._next_id, self._next_id + len(new))
            self._next_id += len(new)

        return self._publish(t)

    def measurements(self) -> tuple[np.ndarray, np.ndarray]:
        """The detections matched in the last step to the published tracks.

        Returns:
            ``(track_id (K,) int64, z (K, 2) metres)`` in the order of the last published tracks;
            ``z`` is NaN for a coasting track. A smoother downstream uses these as its measurements.
        """
        sel = self._published()
        return self._id[sel].copy(), self._z[sel].copy()

    def correct(self, track_id: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> None:
        """Replace the state mean of published tracks with an external estimate (a smoother's).

        The covariance is kept: it only gates the next association. Acceleration (CA) is kept.

        Args:
            track_id: (K,) int64 published ids; unknown ids raise.
            pos, vel: (K, 2) metres and m/s, world frame.
        Raises:
            InputError: an id that is not a live published track, or mismatched shapes.
        """
        track_id = np.asarray(track_id, dtype=np.int64)
        pos, vel = np.asarray(pos, dtype=np.float64), np.asarray(vel, dtype=np.float64)
        if pos.shape != (len(track_id), 2) or vel.shape != (len(track_id), 2):
            raise InputError(f"VanillaMOT.correct: expected pos and vel ({len(track_id)}, 2), "
                             f"found {pos.shape} and {vel.shape}")
        live = {int(a): i for i, a in enumerate(self._id.tolist()) if a >= 0}
        missing = [int(a) for a in track_id.tolist() if int(a) not in live]
        if missing:
            raise InputError(f"VanillaMOT.correct: no live track with id {missing[0]}")
        rows = np.array([live[int(a)] for a in track_id.tolist()], dtype=np.int64)
        self._x[rows, :2] = pos
        self._x[rows, 2:4] = vel

    def _published(self) -> np.ndarray:
        sel = np.flatnonzero(self._id >= 0)
        return sel[np.argsort(self._id[sel])]

    def _publish(self, t: float) -> Tracks:
        sel = self._published()
        x = self._x[sel]
        status = np.where(self._matched[sel], TrackStatus.CONFIRMED, TrackStatus.COASTING).astype(np.int8)
        return Tracks(t, self._id[sel], x[:, :2], x[:, 2:4], self._P[sel][:, :4, :4], status,
                      self._hits[sel], t - self._last_hit_t[sel])
