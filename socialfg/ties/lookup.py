r"""Cartesian, sensor-prefiltered log rasters of the tie histograms, for fast map products.

Paper §Imputing New Pedestrians (eq:product_p(ties)): each detection :math:`z_i` contributes
:math:`\int p(\delta(x_i, x) \mid \tau, \mathcal{H})\, p(z_i \mid x_i)\, dx_i`; "if the sensor model is
Gaussian, the integrals can be evaluated using pre-filtered versions of the maps". A
:class:`TieLookup` caches, for ``kind`` in ``("strong", "absent")``, such a pre-filtered map on a
Cartesian raster in the agent frame (x forward, y left) and answers log values at world points.
"""
from __future__ import annotations

import logging
import math
from typing import Final

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter

from socialfg.errors import InputError, ShapeError
from socialfg.geometry import to_local
from socialfg.types import GridSpec, TieModel

logger = logging.getLogger(__name__)

KINDS: Final = ("strong", "absent")
LOG_FLOOR: Final = 1e-3  # mean-one values are floored here before the log (empty bins: strong, finite evidence)


def mean_one_density(model: TieModel, kind: str) -> NDArray:
    r"""A histogram divided by its area-weighted mean over the disk: 1 = "no information".

    For a density that integrates to 1 this is ``density * pi r_max^2``; it equals the padding
    ``p = 1`` used outside the disk (paper §Implementation Details).

    Choice: a histogram with no mass (all zeros) becomes all ones (no information).

    Args:
        model: the learned tie histograms.
        kind: ``"strong"`` or ``"absent"``.
    Returns:
        (Br, Bt) float64, dimensionless, area-weighted mean 1 over the disk.
    """
    if kind not in KINDS:
        raise InputError(f"mean_one_density: kind must be one of {KINDS}, found {kind!r}")
    dens = np.asarray(getattr(model, kind), dtype=np.float64)
    areas = model.bin_areas()
    mean = float(np.sum(dens * areas) / np.sum(areas))
    if not mean > 0:
        return np.ones_like(dens)
    return dens / mean


class TieLookup:
    r"""Cached agent-frame rasters of :math:`\log\big((p_\tau / \bar p_\tau) * \mathcal{N}(0, \sigma^2 I)\big)`.

    Built once per :class:`TieModel`; every map product of the imputation reads from it.

    Construction, per kind (``strong``, ``absent``):

    1. the polar histogram is made mean-one (:func:`mean_one_density`) and sampled at the nodes of a
       square Cartesian raster in the *agent frame* (x forward, y left), node ``(j, i)`` at
       ``((i - n) / cells_per_m, (j - n) / cells_per_m)``, with the padding ``model.padding``
       (paper: 1) outside the disk ``r < r_max``;
    2. it is convolved, still in the agent frame, with the Gaussian sensor model
       :math:`\mathcal{N}(0, \sigma^2 I)` (paper: pre-filtered maps; an isotropic Gaussian is
       rotation invariant, so filtering in the agent frame equals filtering in the world frame);
    3. values are floored at :data:`LOG_FLOOR` and the log is stored.

    Choice: nodes with ``r > r_max`` are set to log 1 = 0 after filtering: the paper only uses
    agents within ``r_max`` of a query point, so an agent contributes no term beyond ``r_max``.
    Lookups are bilinear, hence continuous everywhere (the term fades to 0 over one raster cell at
    the rim), which keeps incremental and full map updates numerically equal.

    Args:
        model: tie histograms (``r_edges``, ``theta_edges``, ``strong``, ``absent``).
        cells_per_m: raster resolution, cells per metre (finer than the occupancy grid is fine,
            e.g. twice its 8 cells/m).
        sensor_sigma_m: standard deviation of the Gaussian sensor model, metres (0 = no filter).
    """

    def __init__(self, model: TieModel, *, cells_per_m: float, sensor_sigma_m: float) -> None:
        if not cells_per_m > 0:
            raise InputError(f"TieLookup: cells_per_m must be > 0, found {cells_per_m}")
        if not sensor_sigma_m >= 0:
            raise InputError(f"TieLookup: sensor_sigma_m must be >= 0, found {sensor_sigma_m}")
        self.model = model
        self.cells_per_m = float(cells_per_m)
        self.sensor_sigma_m = float(sensor_sigma_m)
        self.r_max_m = model.r_max_m
        self.n = int(math.ceil(self.r_max_m * self.cells_per_m)) + 2  # half-size in nodes
        size = 2 * self.n + 1
        c = (np.arange(size) - self.n) / self.cells_per_m
        gx, gy = np.meshgrid(c, c)  # [j, i] = (y, x)
        r = np.hypot(gx, gy)
        th = np.arctan2(gy, gx)
        inside = r < self.r_max_m
        n_r, n_t = model.strong.shape
        ir = np.clip(np.searchsorted(model.r_edges, r, side="right") - 1, 0, n_r - 1)
        it = np.clip(np.searchsorted(model.theta_edges, th, side="right") - 1, 0, n_t - 1)
        rasters = []
        for kind in KINDS:
            lin = np.where(inside, mean_one_density(model, kind)[ir, it], model.padding)
            if self.sensor_sigma_m > 0:
                lin = gaussian_filter(lin, sigma=self.sensor_sigma_m * self.cells_per_m,
                                      mode="constant", cval=model.padding)
            lg = np.log(np.maximum(lin, LOG_FLOOR))
            lg[r > self.r_max_m] = 0.0
            rasters.append(lg)
        self._log = np.stack(rasters)  # (2, size, size), [kind, y node, x node]
        self._log.setflags(write=False)
        self._flat = self._log.reshape(2, -1)
        self._size = size
        self._box_cache: dict[tuple[float, float], NDArray] = {}
        self._disk_cache: dict[float, NDArray] = {}

    # -- raw raster access -------------------------------------------------------------------

    def raster(self, kind: str) -> NDArray:
        """(S, S) float64 log raster of ``kind``, agent frame, indexed ``[y node, x node]``."""
        return self._log[_kind_index(kind)]

    def _local_log(self, local: NDArray) -> NDArray:
        """Bilinear log values of both kinds at agent-frame points (..., 2) -> (2, ...)."""
        u = np.clip(local[..., 0] * self.cells_per_m + self.n, 0.0, self._size - 1.0)
        v = np.clip(local[..., 1] * self.cells_per_m + self.n, 0.0, self._size - 1.0)
        i0 = np.minimum(u.astype(np.int64), self._size - 2)
        j0 = np.minimum(v.astype(np.int64), self._size - 2)
        fu = u - i0
        fv = v - j0
        k00 = j0 * self._size + i0
        f = self._flat
        v00 = f[:, k00]
        v01 = f[:, k00 + 1]
        v10 = f[:, k00 + self._size]
        v11 = f[:, k00 + self._size + 1]
        return (v00 + fu * (v01 - v00)) * (1.0 - fv) + (v10 + fu * (v11 - v10)) * fv

    # -- public lookups ----------------------------------------------------------------------

    def log_values(self, kind: str, pos_i: NDArray, heading_i: float, points: NDArray) -> NDArray:
        r"""Log pre-filtered mean-one tie map of agent i at world points.

        Args:
            kind: ``"strong"`` or ``"absent"``.
            pos_i: (2,) float64, metres, world frame.
            heading_i: radians, world frame.
            points: (n, 2) float64, metres, world frame.
        Returns:
            (n,) float64 log values; 0 (log of the padding 1) beyond ``r_max``.
        """
        k = _kind_index(kind)
        local = to_local(np.asarray(points, dtype=np.float64).reshape(-1, 2), pos_i, heading_i)
        return self._local_log(local)[k]

    def disk_offsets(self, cells_per_m: float) -> NDArray:
        """(n, 2) int64 ``(dy, dx)`` cell offsets covering every cell within :attr:`support_m` of
        any point of the centre cell, for a grid of ``cells_per_m`` (cached)."""
        key = float(cells_per_m)
        off = self._disk_cache.get(key)
        if off is None:
            rad = self.support_m * key + math.sqrt(0.5) + 1e-9
            m = int(math.ceil(rad))
            dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
            keep = np.hypot(dy, dx) <= rad
            off = np.stack([dy[keep], dx[keep]], axis=1).astype(np.int64)
            off.setflags(write=False)
            self._disk_cache[key] = off
        return off

    def grid_disk_values(self, grid: GridSpec, pos: NDArray, heading: NDArray
                         ) -> tuple[NDArray, NDArray, NDArray]:
        """Log tie maps of many agents at the grid cells within ``r_max`` of each (vectorised).

        Args:
            grid: the occupancy grid.
            pos: (M, 2) float64, metres, world frame.
            heading: (M,) float64, radians, world frame.
        Returns:
            flat: (M, n) int64 flat cell index ``iy * W + ix``, -1 where the cell is off the grid;
            log_strong, log_absent: (M, n) float64 (0 where ``flat == -1``).
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        heading = np.asarray(heading, dtype=np.float64).reshape(-1)
        if len(heading) != len(pos):
            raise ShapeError(f"grid_disk_values: {len(pos)} positions but {len(heading)} headings")
        off = self.disk_offsets(grid.cells_per_m)
        h, w = grid.shape
        cpm = grid.cells_per_m
        iy0 = np.floor((pos[:, 1] - grid.origin[1]) * cpm).astype(np.int64)
        ix0 = np.floor((pos[:, 0] - grid.origin[0]) * cpm).astype(np.int64)
        iy = iy0[:, None] + off[None, :, 0]
        ix = ix0[:, None] + off[None, :, 1]
        ok = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
        # Centre-minus-agent deltas, world frame.
        dxw = grid.origin[0] + (ix + 0.5) / cpm - pos[:, 0:1]
        dyw = grid.origin[1] + (iy + 0.5) / cpm - pos[:, 1:2]
        c = np.cos(heading)[:, None]
        s = np.sin(heading)[:, None]
        local = np.stack([c * dxw + s * dyw, -s * dxw + c * dyw], axis=-1)
        vals = self._local_log(local)
        vals[:, ~ok] = 0.0
        flat = np.where(ok, iy * w + ix, -1)
        return flat, vals[0], vals[1]

    def centered_box(self, cells_per_m: float, heading: float) -> NDArray:
        """Log tie maps of an agent standing on a cell centre, on the surrounding square of cells.

        Used for the incremental updates of Alg. 1 (virtual agents sit on cell centres and take
        their community's heading, so a handful of boxes serve every virtual agent). Cached.

        Args:
            cells_per_m: the occupancy grid's resolution.
            heading: radians, world frame.
        Returns:
            (2, B, B) float64, ``[kind, dy + R, dx + R]`` with ``B = 2R + 1``; kind 0 = strong.
        """
        key = (float(cells_per_m), float(heading))
        box = self._box_cache.get(key)
        if box is None:
            m = self.box_radius(cells_per_m)
            d = np.arange(-m, m + 1) / float(cells_per_m)
            dxw, dyw = np.meshgrid(d, d)
            c, s = math.cos(heading), math.sin(heading)
            local = np.stack([c * dxw + s * dyw, -s * dxw + c * dyw], axis=-1)
            box = self._local_log(local)
            box.setflags(write=False)
            self._box_cache[key] = box
        return box

    def box_radius(self, cells_per_m: float) -> int:
        """Half-size R, in cells, of :meth:`centered_box`."""
        return int(math.ceil(self.support_m * cells_per_m))

    @property
    def support_m(self) -> float:
        """Radius beyond which every lookup is exactly 0: ``r_max`` plus one raster diagonal."""
        return self.r_max_m + math.sqrt(2.0) / self.cells_per_m + 1e-9


def _kind_index(kind: str) -> int:
    try:
        return KINDS.index(kind)
    except ValueError:
        raise InputError(f"TieLookup: kind must be one of {KINDS}, found {kind!r}") from None
