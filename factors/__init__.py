"""GTSAM factors of socialfg (installed as ``socialfg.factors``).

Each custom factor has a pure numpy function returning its residual and Jacobians, a thin
``CustomFactor`` callback and a ``make_*_factor`` constructor (docs: STYLE.md, GTSAM):

- :mod:`.tie`: social-tie factors, (a) smoothed histogram (:class:`TieSurface`,
  :func:`make_tie_factor`) and (b) max-mixture of Gaussians (:func:`fit_tie_mixture`,
  :func:`make_mixture_tie_factor`);
- :mod:`.occlusion`: keeps virtual agents in blind spots (:class:`OcclusionSurface`,
  :func:`make_occlusion_factor`);
- :mod:`.numerics`: central differences for the Jacobian tests.
"""
from socialfg.factors.numerics import central_difference, central_difference_args
from socialfg.factors.occlusion import OcclusionSurface, make_occlusion_factor, occlusion_residual
from socialfg.factors.tie import (
    HEADING_EPS_MPS,
    Mixture,
    TieSurface,
    agent_frame_tie,
    fit_tie_mixture,
    make_mixture_tie_factor,
    make_tie_factor,
    mixture_tie_residual,
    tie_residual,
)

__all__ = [
    "HEADING_EPS_MPS",
    "Mixture",
    "OcclusionSurface",
    "TieSurface",
    "agent_frame_tie",
    "central_difference",
    "central_difference_args",
    "fit_tie_mixture",
    "make_mixture_tie_factor",
    "make_occlusion_factor",
    "make_tie_factor",
    "mixture_tie_residual",
    "occlusion_residual",
    "tie_residual",
]
