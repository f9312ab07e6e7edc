"""Settings of the factor-graph stage (``socialfg.graph``).

Choice: kept here until the lead moves :class:`GraphConfig` into the ``Config`` tree of
:mod:`socialfg.config` (as ``Config.graph``); the field names and defaults are final. Validation
runs in ``__post_init__`` and names the dotted key ``graph.<field>`` as ``load_config`` does, so it
also guards ``dataclasses.replace`` after the move.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from socialfg.errors import ConfigError

ROBUST_CHOICES = ("huber", "cauchy", "none")


@dataclass(frozen=True)
class GraphConfig:
    window_s: float = 1.0  # sliding window over the last T frames (issue: about 1 s)
    detection_sigma_m: float = 0.15  # isotropic position noise of one detection (= tracking.meas_noise_std_m)
    robust: str = "huber"  # m-estimator on detections: "huber", "cauchy" or "none" (plain Gaussian, ablation)
    robust_k: float = 1.345  # m-estimator threshold in sigmas (Huber 95 % efficiency; Cauchy's is 2.3849)
    motion_qc: float = 0.5  # WNOA power spectral density of the acceleration, m^2/s^3 per axis
    tie_floor_sigma_m: float = 2.0  # broad Gaussian floor under the tie factor, metres
    lm_max_iter: int = 20  # Levenberg-Marquardt outer iterations (linearisations)
    lm_lambda0: float = 1e-3  # initial damping
    lm_tol: float = 1e-6  # stop when the relative error decrease falls below this

    def __post_init__(self) -> None:
        if self.robust not in ROBUST_CHOICES:
            raise ConfigError(f"config key 'graph.robust': expected one of {ROBUST_CHOICES}, found {self.robust!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "robust":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"config key 'graph.{f.name}': expected a finite number, found {value!r}")
            if not value > 0:
                raise ConfigError(f"config key 'graph.{f.name}': expected > 0, found {value!r}")
        if not isinstance(self.lm_max_iter, int):
            raise ConfigError(f"config key 'graph.lm_max_iter': expected an integer, found {self.lm_max_iter!r}")
