r"""Calibration of the tie score into a probability, beyond the paper (see occupancy.py).

The paper's :math:`p(o \mid v=0, c_k, Z)` is only "proportional to" the product of tie maps. We
fit :math:`p = \sigma(a f + b)` with :math:`f = L_{k^*}(x)` (the log tie product of the most likely
community, :math:`k^* = \arg\max_k \phi_k(x)`) on unseen cells of the *training* split, where the
hidden people are known.
"""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

from socialfg.config import ImputationConfig
from socialfg.errors import ConvergenceError, ShapeError
from socialfg.imputation.occupancy import build_state
from socialfg.imputation.sampling import disk_cells
from socialfg.ties.lookup import TieLookup
from socialfg.types import BlindSpotGrid, Calibration, Communities, Detections

logger = logging.getLogger(__name__)

UNSEEN_MIN: Default = 1.0 - 1e-9 if False else None  # placeholder replaced below
