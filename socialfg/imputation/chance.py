"""Method ``uniform``: Algorithm 1's counts placed by chance (a baseline beyond the paper).

The question it answers: does q(x) *place* the hidden people, or does Algorithm 1 only gain by
*counting* them? ``uniform`` keeps each hypothesis' number of virtual agents from Algorithm 1 and
the cells it could have drawn from (q > 0 within r_nav: unseen, walkable, clear of every detected
body), and draws the agents uniformly among those cells, with the same body exclusion between
them. Any gain of ``ties`` over ``uniform`` in MSE or hidden-person precision is q's localisation;
the gain of ``uniform`` over ``vanilla`` is the count's (docs/choices.md, "Hidden precision
against chance").
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import ShapeError
from socialfg.imputation.sampling import disk_cells
from socialfg.types import Hypothesis, OccupancyGrid


def allowed_cells(q: OccupancyGrid, *, robot_pos: NDArray, r_nav_m: float) -> NDArray:
    """Flat indices of the cells Algorithm 1 can draw from: q > 0 and centre within ``r_nav_m`` of
    the robot (q is 0 where the cell is seen, not walkable, or within the body exclusion of a
    detection), in row-major order."""
    robot_pos = np.asarray(robot_pos, dtype=np.float64).reshape(-1)
    if robot_pos.shape != (2,):
        raise ShapeError(f"allowed_cells: robot_pos must have shape (2,), found {robot_pos.shape}")
    near = disk_cells(q.grid, robot_pos, r_nav_m)
    return near[q.q.ravel()[near] > 0]


def uniform_placement(q: OccupancyGrid, counts: Sequence[int], *, robot_pos: NDArray, r_nav_m: float,
                      min_separation_m: float, sensor_sigma_m: float,
                      rng: np.random.Generator) -> list[Hypothesis]:
    """Hypothesis h gets ``counts[h]`` agents at uniformly drawn allowed cells (method ``uniform``).

    Choices: agents sit at cell centres, one after the other, each cell drawn uniformly among the
    allowed cells (:func:`allowed_cells`) farther than ``min_separation_m`` from the agents already
    placed (Algorithm 1's body exclusion); fewer agents when no cell is left. Velocity 0, community
    0, covariance ``sensor_sigma_m² I``, error 0: nothing here is a belief about motion or groups.
    Hypothesis h draws from the h-th child of ``rng.spawn(len(counts))``.

    Args:
        q: the frame's occupancy map (only its support is read).
        counts: (H,) virtual agents per hypothesis (Algorithm 1's).
        robot_pos: (2,) metres, world frame.
        r_nav_m, min_separation_m, sensor_sigma_m: as in ``ImputationConfig``.
        rng: random generator.
    Returns:
        ``len(counts)`` hypotheses.
    """
    if any(int(c) < 0 for c in counts):
        raise ShapeError(f"uniform_placement: counts must be >= 0, found {list(counts)}")
    cells = allowed_cells(q, robot_pos=robot_pos, r_nav_m=r_nav_m)
    centres = q.grid.centers().reshape(-1, 2)[cells]
    var = sensor_sigma_m**2
    hyps = []
    for h, (count, g) in enumerate(zip(counts, rng.spawn(len(counts)))):
        free = np.ones(len(cells), dtype=bool)
        picked: list[int] = []
        for _ in range(int(count)):
            left = np.flatnonzero(free)
            if len(left) == 0:
                break
            j = int(left[g.integers(len(left))])
            picked.append(j)
            free &= np.sum((centres - centres[j]) ** 2, axis=1) > min_separation_m**2
        v = len(picked)
        hyps.append(Hypothesis(h=h, pos=centres[picked].reshape(v, 2), vel=np.zeros((v, 2)),
                               community=np.zeros(v, dtype=np.int64),
                               cov=np.broadcast_to(var * np.eye(2), (v, 2, 2)).copy(), error=0.0))
    return hyps
