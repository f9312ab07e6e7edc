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


BOX_CACHE_SIZE = 64  # centred boxes kept (one per community heading in use)
NODE_QUANTUM: Final = 2.0**-20  # raster cells: agent-frame coordinates are snapped to this before rounding
_SNAP: Final = 1.5 * 2.0**52 * NODE_QUANTUM  # x + _SNAP - _SNAP rounds x to a multiple of NODE_QUANTUM


def _agent_cells(grid: GridSpec, pos: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Row and column (M,) int64 of each agent's cell (may lie off the grid) and that cell's
    centre (M, 2), metres: the tie maps are read from the centre, shifted by the agent's offset."""
    cpm = grid.cells_per_m
    iy = np.floor((pos[:, 1] - grid.origin[1]) * cpm).astype(np.int64)
    ix = np.floor((pos[:, 0] - grid.origin[0]) * cpm).astype(np.int64)
    return iy, ix, np.stack([grid.origin[0] + (ix + 0.5) / cpm, grid.origin[1] + (iy + 0.5) / cpm], axis=1)


def nearest_node(a: NDArray) -> NDArray:
    """The nearest raster node of agent-frame coordinates ``a`` (raster cells from the agent), in place.

    Choice (docs/choices.md, "Nearest raster node"): ``a`` is first snapped to a multiple of
    :data:`NODE_QUANTUM` (2^-20 cells, far below any physical scale), then rounded half to even.
    Both make the choice of node a property of the geometry, not of float rounding:

    * a coordinate exactly half-way between two nodes (a detection standing still on a grid cell
      edge is one for a whole row of cells: its offset to each cell centre is a half-integer number
      of cells) rounds the same way as its mirror image, ``rint(-a) = -rint(a)``, so the
      direction-free lookups turn with the scene under quarter turns (it was ``floor(a + 0.5)``:
      ties up, so a quarter turn read the neighbouring node for that row, q off by up to 0.16);
    * a coordinate a rounding error away from half-way (the same scene translated by a fraction
      of a float's step, or turned: ``cos(h + pi/2)`` is not exactly ``-sin(h)``) is snapped back
      onto it first, so it takes the same node.

    Args:
        a: float64 array, |a| < 2^31, overwritten.
    Returns:
        ``a``, holding integer-valued float64 node offsets.
    """
    a += _SNAP
    a -= _SNAP
    return np.rint(a, out=a)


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

    Each kind also has a *direction-free* raster, for an agent with no heading (NaN: it never
    moved): the same steps on the histogram averaged over its angular bins, a map of the distance
    alone. Its raster is symmetric under quarter turns and mirror images, so lookups from such an
    agent turn with the scene (choice: docs/choices.md, "People standing still").

    Choice: nodes with ``r > r_max`` are set to log 1 = 0 after filtering: the paper only uses
    agents within ``r_max`` of a query point, so an agent contributes no term beyond ``r_max``.
    Lookups take the nearest raster node (the raster is already smooth after the sensor filter),
    with a tie rule that does not depend on float rounding (:func:`nearest_node`); grid lookups and the boxes of virtual agents use the same arithmetic
    so incremental and full map updates agree.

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
        # Half-size in nodes: r_max plus a 0.5 m margin, so that grids of >= 4 cells/m stay inside.
        self.n = int(math.ceil((self.r_max_m + 0.5) * self.cells_per_m)) + 2
        size = 2 * self.n + 1
        c = (np.arange(size) - self.n) / self.cells_per_m
        gx, gy = np.meshgrid(c, c)  # [j, i] = (y, x)
        r = np.hypot(gx, gy)
        th = np.arctan2(gy, gx)
        inside = r < self.r_max_m
        n_r, n_t = model.strong.shape
        ir = np.clip(np.searchsorted(model.r_edges, r, side="right") - 1, 0, n_r - 1)
        it = np.clip(np.searchsorted(model.theta_edges, th, side="right") - 1, 0, n_t - 1)
        dens = [mean_one_density(model, kind) for kind in KINDS]
        directed = [np.where(inside, d[ir, it], model.padding) for d in dens]
        free = [np.where(inside, d.mean(axis=1)[ir], model.padding) for d in dens]  # equal-angle bins
        rasters = [self._log_raster(lin, r) for lin in directed + free]
        self._log = np.stack(rasters)  # (4, size, size), [strong, absent, strong free, absent free]
        self._log.setflags(write=False)
        self._flat = self._log.reshape(-1)  # raster r's node k is at r * size**2 + k
        self._size = size
        self._box_cache: dict[tuple[float, float | None], NDArray] = {}
        self._disk_cache: dict[float, NDArray] = {}
        self._disk_cache_f: dict[float, tuple[NDArray, NDArray]] = {}

    def _log_raster(self, lin: NDArray, r: NDArray) -> NDArray:
        """Steps 2-3 of the construction: sensor filter, floor, log; 0 beyond ``r_max``."""
        if self.sensor_sigma_m > 0:
            lin = gaussian_filter(lin, sigma=self.sensor_sigma_m * self.cells_per_m,
                                  mode="constant", cval=self.model.padding)
        lg = np.log(np.maximum(lin, LOG_FLOOR))
        lg[r > self.r_max_m] = 0.0
        return lg

    # -- raw raster access -------------------------------------------------------------------

    def raster(self, kind: str, *, directed: bool = True) -> NDArray:
        """(S, S) float64 log raster of ``kind``, agent frame, indexed ``[y node, x node]``
        (``directed=False``: the direction-free raster of an agent with no heading)."""
        return self._log[_kind_index(kind) + (0 if directed else 2)]

    def _local_log(self, local: NDArray, *, directed: bool = True) -> NDArray:
        """Nearest-node (:func:`nearest_node`) log values of both kinds at agent-frame points (..., 2) -> (2, ...)."""
        last = self._size - 1
        u = np.clip(nearest_node(local[..., 0] * self.cells_per_m) + self.n, 0, last).astype(np.int64)
        v = np.clip(nearest_node(local[..., 1] * self.cells_per_m) + self.n, 0, last).astype(np.int64)
        k = v * self._size + u
        k += (0 if directed else 2) * self._size**2
        return np.stack([self._flat[k], self._flat[k + self._size**2]])

    def _offset_log(self, oy: NDArray, ox: NDArray, grid_cpm: float, heading: NDArray,
                    shift: NDArray) -> tuple[NDArray, NDArray]:
        """Log values of both kinds at cells ``(oy, ox)`` from M agents (the hot path).

        Agent i sees cell offset ``d = (ox, oy) / grid_cpm + shift_i`` (world frame, metres) at
        :math:`R_i^\top d`; the raster node is the nearest one (:func:`nearest_node`). Offsets must stay inside the
        raster (checked by :meth:`disk_offsets`). An agent with no heading (NaN) reads the
        direction-free rasters, unrotated.

        Args:
            oy, ox: (n,) float64 cell offsets.
            grid_cpm: grid cells per metre.
            heading: (M,) radians; NaN = no heading.
            shift: (M, 2) metres, world frame.
        Returns:
            two (M, n) float64 arrays, strong and absent.
        """
        free = np.isnan(heading)
        any_free = bool(free.any())
        if any_free:
            heading = np.where(free, 0.0, heading)
        c = np.cos(heading)[:, None]
        s = np.sin(heading)[:, None]
        sc = self.cells_per_m / grid_cpm
        bx = self.cells_per_m * (c[:, 0] * shift[:, 0] + s[:, 0] * shift[:, 1])
        by = self.cells_per_m * (-s[:, 0] * shift[:, 0] + c[:, 0] * shift[:, 1])
        ux = (c * sc) * ox
        ux += (s * sc) * oy
        ux += bx[:, None]
        uy = (-s * sc) * ox
        uy += (c * sc) * oy
        uy += by[:, None]
        nearest_node(ux)
        nearest_node(uy)
        uy += self.n
        uy *= self._size
        uy += ux
        k = uy.astype(np.int64)
        k += self.n
        if any_free:  # rows of agents without a heading: the direction-free rasters (2 and 3)
            k += np.where(free, 2 * self._size**2, 0)[:, None]
        return np.take(self._flat, k), np.take(self._flat, k + self._size**2)

    # -- public lookups ----------------------------------------------------------------------

    def log_values(self, kind: str, pos_i: NDArray, heading_i: float, points: NDArray) -> NDArray:
        r"""Log pre-filtered mean-one tie map of agent i at world points.

        Args:
            kind: ``"strong"`` or ``"absent"``.
            pos_i: (2,) float64, metres, world frame.
            heading_i: radians, world frame; NaN = no heading (the direction-free map).
            points: (n, 2) float64, metres, world frame.
        Returns:
            (n,) float64 log values (nearest raster node); 0 (log of the padding 1) beyond
            :attr:`support_m`.
        """
        k = _kind_index(kind)
        directed = not math.isnan(heading_i)
        local = to_local(np.asarray(points, dtype=np.float64).reshape(-1, 2), pos_i,
                         heading_i if directed else 0.0)
        return self._local_log(local, directed=directed)[k]

    def disk_offsets(self, cells_per_m: float) -> NDArray:
        """(n, 2) int64 ``(dy, dx)`` cell offsets covering every cell within :attr:`support_m` of
        any point of the centre cell, for a grid of ``cells_per_m`` (cached).

        Raises:
            InputError: a grid so coarse that the disk leaves the raster.
        """
        key = float(cells_per_m)
        off = self._disk_cache.get(key)
        if off is None:
            rad = self.support_m * key + math.sqrt(0.5) + 1e-9
            if (rad + math.sqrt(0.5)) / key > self.extent_m:
                raise InputError(f"TieLookup: grid of {key} cells/m too coarse for the raster extent")
            m = int(math.ceil(rad))
            dy, dx = np.mgrid[-m:m + 1, -m:m + 1]
            keep = np.hypot(dy, dx) <= rad
            off = np.stack([dy[keep], dx[keep]], axis=1).astype(np.int64)
            off.setflags(write=False)
            self._disk_cache[key] = off
            self._disk_cache_f[key] = (off[:, 0].astype(np.float64), off[:, 1].astype(np.float64))
        return off

    def grid_disk_values(self, grid: GridSpec, pos: NDArray, heading: NDArray
                         ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Log tie maps of many agents at the grid cells within reach of each (vectorised).

        Args:
            grid: the occupancy grid.
            pos: (M, 2) float64, metres, world frame.
            heading: (M,) float64, radians, world frame; NaN = no heading.
        Returns:
            iy, ix: (M,) int64 cell of each agent (may lie off the grid);
            log_strong, log_absent: (M, n) float64 at the cells ``(iy + dy, ix + dx)`` for the
            offsets of :meth:`disk_offsets` (cells off the grid included).
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        heading = np.asarray(heading, dtype=np.float64).reshape(-1)
        if len(heading) != len(pos):
            raise ShapeError(f"grid_disk_values: {len(pos)} positions but {len(heading)} headings")
        cpm = grid.cells_per_m
        self.disk_offsets(cpm)
        oy, ox = self._disk_cache_f[float(cpm)]
        iy, ix, centre = _agent_cells(grid, pos)
        ls, la = self._offset_log(oy, ox, cpm, heading, centre - pos)
        return iy, ix, ls, la

    def cell_pair_values(self, grid: GridSpec, pos: NDArray, heading: NDArray, cells: NDArray
                         ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Log tie maps of M agents at the flat grid ``cells`` within reach of each: the entries of
        :meth:`grid_disk_values` that land on those cells, without the rest of the disks.

        Each value is computed by the same arithmetic as there, so it is the same number; used
        where only a few cells matter (q is 0 wherever the robot sees or nobody can stand).

        Args:
            grid: the occupancy grid; pos: (M, 2) metres; heading: (M,) radians, NaN = none.
            cells: (n,) int64 flat cell indices (row-major) of ``grid``.
        Returns:
            agent, cell: (P,) int64 pair indices into ``pos`` and ``cells``, agent-major (each agent's
            pairs in increasing ``cells`` position); log_strong, log_absent: (P,) float64.
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        heading = np.asarray(heading, dtype=np.float64).reshape(-1)
        if len(heading) != len(pos):
            raise ShapeError(f"cell_pair_values: {len(pos)} positions but {len(heading)} headings")
        cpm = grid.cells_per_m
        off = self.disk_offsets(cpm)
        m = int(np.abs(off).max()) if len(off) else 0
        in_disk = np.zeros((2 * m + 1, 2 * m + 1), dtype=bool)
        in_disk[off[:, 0] + m, off[:, 1] + m] = True
        iy, ix, centre = _agent_cells(grid, pos)
        cy, cx = np.divmod(np.asarray(cells, dtype=np.int64), grid.shape[1])
        dy = cy[None, :] - iy[:, None]
        dx = cx[None, :] - ix[:, None]
        near = (np.abs(dy) <= m) & (np.abs(dx) <= m)
        near[near] = in_disk[dy[near] + m, dx[near] + m]
        agent, cell = np.nonzero(near)
        empty = np.zeros(0)
        if not len(agent):
            return agent.astype(np.int64), cell.astype(np.int64), empty, empty
        ls, la = self._offset_log(dy[agent, cell].astype(np.float64)[:, None], dx[agent, cell].astype(np.float64)[:, None],
                                  cpm, heading[agent], (centre - pos)[agent])
        return agent.astype(np.int64), cell.astype(np.int64), ls[:, 0], la[:, 0]

    def centered_box(self, cells_per_m: float, heading: float) -> NDArray:
        """Log tie maps of an agent standing on a cell centre, on the surrounding square of cells.

        Used for the incremental updates of Alg. 1 (virtual agents sit on cell centres and take
        their community's heading, so a handful of boxes serve every virtual agent). Same
        arithmetic as :meth:`grid_disk_values` on the same disk offsets (0 elsewhere in the box),
        so both give identical values. Cached.

        Args:
            cells_per_m: the occupancy grid's resolution.
            heading: radians, world frame; NaN = no heading (a still community).
        Returns:
            (3, B, B) float64, ``[kind, dy + R, dx + R]`` with ``B = 2R + 1``; kind 0 = strong,
            1 = absent, 2 = strong - absent.
        """
        key = (float(cells_per_m), None if math.isnan(heading) else float(heading))
        box = self._box_cache.get(key)
        if box is None:
            m = self.box_radius(cells_per_m)
            off = self.disk_offsets(cells_per_m)
            oy, ox = self._disk_cache_f[float(cells_per_m)]
            ls, la = self._offset_log(oy, ox, float(cells_per_m), np.array([heading]), np.zeros((1, 2)))
            box = np.zeros((3, 2 * m + 1, 2 * m + 1))
            box[0, off[:, 0] + m, off[:, 1] + m] = ls[0]
            box[1, off[:, 0] + m, off[:, 1] + m] = la[0]
            box[2] = box[0] - box[1]
            box.setflags(write=False)
            if len(self._box_cache) >= BOX_CACHE_SIZE:  # bounded: headings change every frame
                self._box_cache.pop(next(iter(self._box_cache)))
            self._box_cache[key] = box
        return box

    def box_radius(self, cells_per_m: float) -> int:
        """Half-size R, in cells, of :meth:`centered_box` (covers :meth:`disk_offsets`)."""
        return int(np.abs(self.disk_offsets(cells_per_m)).max())

    @property
    def support_m(self) -> float:
        """Radius beyond which every lookup is exactly 0: ``r_max`` plus one raster diagonal."""
        return self.r_max_m + math.sqrt(2.0) / self.cells_per_m + 1e-9

    @property
    def extent_m(self) -> float:
        """Half-side of the raster, metres."""
        return (self.n + 0.5) / self.cells_per_m


def _kind_index(kind: str) -> int:
    try:
        return KINDS.index(kind)
    except ValueError:
        raise InputError(f"TieLookup: kind must be one of {KINDS}, found {kind!r}") from None
