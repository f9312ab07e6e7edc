"""The factor graph: keys, noise models, the Python-driven Levenberg–Marquardt loop, marginals."""
from socialfg.graph.config import GraphConfig
from socialfg.graph.keys import format_key, u_key, unpack_key, v_key, x_key
from socialfg.graph.noise import detection_noise, motion_noise, motion_psd, tie_floor_noise, wnoa_covariance
from socialfg.graph.solve import LmResult, levenberg_marquardt, marginal_covariances

__all__ = [
    "GraphConfig",
    "LmResult",
    "detection_noise",
    "format_key",
    "levenberg_marquardt",
    "marginal_covariances",
    "motion_noise",
    "motion_psd",
    "tie_floor_noise",
    "u_key",
    "unpack_key",
    "v_key",
    "wnoa_covariance",
    "x_key",
]
