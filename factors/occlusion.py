r"""Occlusion factor for virtual agents: stay where the LiDAR could not see.

Paper §Imputing New Pedestrians: hidden people are imputed where :math:`p(v(x) = 0)` is high
(eq:marginalized-2 weighs every location by :math:`p(v=0)`). In the factor graph a virtual agent
at :math:`u` pays for standing in space the LiDAR saw free; the penalty must be smooth so that the
optimiser can push the agent back into the blind spot.

:math:`r(u) = d(u) / \sigma_{occ}`, where :math:`d` is the distance from :math:`u` to the nearest
unseen cell (0 inside unseen cells), from a Euclidean distance transform of the
:class:`~socialfg.types.BlindSpotGrid`, interpolated by a bicubic spline.
"""
from __future__ import annotations

import logging
from functools import partial
from typing import Final

import gtsam
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RectBivariateSpline
from scipy.ndimage import distance_transform_edt

from socialfg.errors import InputError, ShapeError
from socialfg.types import BlindSpotGrid

logger = logging.getLogger(__name__)

UNSEEN_THRESHOLD: Final = 0.5  # a cell is unseen when p_unseen >= this (as evaluation.runner)
PAD_CELLS: Final = 4  # unseen border added around the grid (outside = unseen)


class OcclusionSurface:
    r"""Smooth distance :math:`d(u)` (metres) from a world point to the unseen region.

    Construction:

    1. Unseen cells: ``p_unseen >= 0.5``; the grid is padded by :data:`PAD_CELLS` unseen cells,
       since outside the grid nothing was seen.
    2. :math:`d` at cell centres: ``distance_transform_edt`` of the seen cells (distance, in cells,
       to the nearest unseen centre) minus half a cell, clipped at 0, divided by ``cells_per_m``.
       Choice: the half cell puts :math:`d \approx 0` on the unseen region's edge rather than one
       cell inside the seen space (:math:`d` = 1/16 m in the first seen cell at 8 cells/m).
    3. An interpolating bicubic spline of :math:`d` over the padded cell centres; it is exact at
       the centres (0 in every unseen cell) and may undershoot by a few millimetres next to the
       boundary.

    Choice: beyond the padded grid :math:`d = 0` (unseen, no penalty); the padding makes the
    spline 0 there already, so the penalty is continuous across the grid's edge. With a
    ``walkable`` mask (the social model's walkable prior on this grid, beyond the paper) the target
    region is the unseen cells that are also walkable: the refinement of a hypothesis must not carry
    a virtual agent out of where people walk, which Algorithm 1's q already excludes.

    Attributes:
        x_range, y_range: (lo, hi) metres, world frame, box of the padded cell centres.
        cells_per_m: grid resolution.
    """

    def __init__(self, blind: BlindSpotGrid, walkable: NDArray | None = None) -> None:
        grid = blind.grid
        cpm = float(grid.cells_per_m)
        unseen = np.asarray(blind.p_unseen) >= UNSEEN_THRESHOLD
        if walkable is not None:  # a hidden person stands where people walk: unseen *and* walkable
            wmask = np.asarray(walkable, dtype=bool)
            if wmask.shape != unseen.shape:
                raise ShapeError(f"OcclusionSurface: walkable mask {wmask.shape} does not match the grid {unseen.shape}")
            unseen = unseen & wmask
        padded = np.pad(unseen, PAD_CELLS, mode="constant", constant_values=True)
        dist = np.maximum(distance_transform_edt(~padded) - 0.5, 0.0) / cpm  # [iy, ix], metres
        h, w = padded.shape
        xs = grid.origin[0] + (np.arange(w) - PAD_CELLS + 0.5) / cpm
        ys = grid.origin[1] + (np.arange(h) - PAD_CELLS + 0.5) / cpm
        self.cells_per_m = cpm
        self.x_range = (float(xs[0]), float(xs[-1]))
        self.y_range = (float(ys[0]), float(ys[-1]))
        self._spline = RectBivariateSpline(xs, ys, dist.T, kx=3, ky=3, s=0)  # [ix, iy]
        # derivative splines, built once: ev(..., dx=1) would rebuild them at every call (~40 us)
        self._spline_dx = self._spline.partial_derivative(1, 0)
        self._spline_dy = self._spline.partial_derivative(0, 1)
        logger.debug("OcclusionSurface: %d x %d cells, %.0f %% unseen, max d %.2f m", grid.shape[0],
                     grid.shape[1], 100.0 * unseen.mean(), float(dist.max()))

    def _inside(self, x: NDArray, y: NDArray) -> NDArray:
        return ((x > self.x_range[0]) & (x < self.x_range[1])
                & (y > self.y_range[0]) & (y < self.y_range[1]))

    def distance(self, u: NDArray) -> NDArray:
        """Vectorised d(u).

        Args:
            u: (..., 2) float64, metres, world frame.
        Returns:
            (...) float64, metres; 0 in unseen cells and beyond the grid.
        """
        p = np.asarray(u, dtype=np.float64)
        x, y = p[..., 0], p[..., 1]
        inside = self._inside(x, y)
        return np.where(inside, self._spline.ev(np.where(inside, x, self.x_range[0]),
                                                np.where(inside, y, self.y_range[0])), 0.0)

    def distance_and_gradient(self, u: NDArray) -> tuple[float, NDArray]:
        """d(u) (metres) and its gradient ((2,) float64, dimensionless) at one world point."""
        x, y = float(u[0]), float(u[1])
        if not (self.x_range[0] < x < self.x_range[1] and self.y_range[0] < y < self.y_range[1]):
            return 0.0, np.zeros(2)
        grad = np.array([float(self._spline_dx(x, y, grid=False)), float(self._spline_dy(x, y, grid=False))])
        return float(self._spline.ev(x, y)), grad

    def distances_and_gradients(self, u: NDArray) -> tuple[NDArray, NDArray]:
        """Vectorised :meth:`distance_and_gradient`: (m,) d and (m, 2) gradients at (m, 2) world points."""
        p = np.asarray(u, dtype=np.float64).reshape(-1, 2)
        d, g = np.zeros(len(p)), np.zeros((len(p), 2))
        inside = self._inside(p[:, 0], p[:, 1])
        if inside.any():
            x, y = p[inside, 0], p[inside, 1]
            d[inside] = self._spline.ev(x, y)
            g[inside, 0] = self._spline_dx(x, y, grid=False)
            g[inside, 1] = self._spline_dy(x, y, grid=False)
        return d, g


def occlusion_residual(surface: OcclusionSurface, u: NDArray, *, sigma_m: float = 1.0
                       ) -> tuple[NDArray, NDArray]:
    r"""Occlusion residual :math:`r(u) = d(u) / \sigma_{occ}` and its Jacobian.

    Args:
        surface: the :class:`OcclusionSurface` of the current blind-spot grid.
        u: (2,) float64, metres, world frame: the virtual agent's position.
        sigma_m: :math:`\sigma_{occ}`, metres (1 = the residual is the distance itself).
    Returns:
        r: (1,) float64, dimensionless; J: (1, 2) float64, 1/m.
    """
    d, g = surface.distance_and_gradient(u)
    return np.array([d / sigma_m]), (g / sigma_m)[None, :]


def _occlusion_error(surface: OcclusionSurface, this: gtsam.CustomFactor, values: gtsam.Values,
                     jacobians: list[NDArray] | None) -> NDArray:
    """CustomFactor callback: key (u,); the noise model carries sigma_occ."""
    r, j = occlusion_residual(surface, values.atPoint2(this.keys()[0]))
    if jacobians is not None:
        jacobians[0] = j
    return r


def make_occlusion_factor(surface: OcclusionSurface, key_u: int, *, sigma_m: float) -> gtsam.CustomFactor:
    r"""Occlusion factor on a virtual agent's ``Point2`` position.

    The unwhitened residual is :math:`d(u)` in metres (:func:`occlusion_residual` with
    ``sigma_m = 1``); ``sigma_m`` goes into an isotropic noise model, so the error is
    :math:`\tfrac12 (d / \sigma_{occ})^2` and ``factor.linearize`` whitens by it.

    Args:
        surface: the :class:`OcclusionSurface`.
        key_u: gtsam key of the virtual agent's position.
        sigma_m: :math:`\sigma_{occ}`, metres: how far into seen-free space costs one sigma.
    Returns:
        A ``gtsam.CustomFactor`` of dimension 1.
    """
    if not sigma_m > 0:
        raise InputError(f"make_occlusion_factor: sigma_m must be > 0, found {sigma_m}")
    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, float(sigma_m)), [key_u],
                              partial(_occlusion_error, surface))
