r"""What casts an unseen cell's shadow: context features of q from the scan itself (beyond the paper).

An unseen cell lies behind the return of the ray nearest its bearing (or on a ray that returned
nothing). Two returns differ: one at a detection (a person the robot believes in: the cell is in
that person's shadow) and one that no detection explains (a wall, or a person the detector and
tracker miss while the scan hits them). How deep the cell lies behind the return says which:
right behind an unexplained return in walkable space stands, more often than anywhere else, a
person nobody tracks; right behind a believed person stands almost nobody (that space is their
own body and the gap the crowd keeps).

Measured on the nested split of HERMES bo-360-090-090 (``experiments/probe_shadow.py``: robots of
55-70 % of the recording; ``docs/choices.md``, "Shadow features"): the share of unseen cells
within 0.5 m of a hidden person is 0.60-0.62 up to 0.6 m behind an unexplained return and
0.04-0.08 up to 1 m behind a believed person, against 0.30 on average; the tie product of the
paper adds nothing there (its fitted slope is -0.02).

Off by default (``imputation.shadow_features = "off"``): on bo-360-075-075 the gate opens with
them and the later robots lose (docs/tuning.md).

The features are indicators (a logistic over them is a step function of each), because the
dependence on depth is not monotone: one-hot depth bins behind each kind of return, one for a ray
without a return, and step functions of the distances to the nearest believed person and to the
robot.
"""
from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray


#: Upper edges (metres behind the return) of the depth bins; the last bin is open.
DEPTH_EDGES_M: Final = (0.3, 0.6, 1.0, 1.5, 2.0, 3.0)
#: A return within this distance of a believed person's centre is that person (a body's radius
#: plus the detector's error).
PERSON_RETURN_M: Final = 0.4
#: Thresholds of the step functions of the distance to the nearest believed person and to the robot.
NEAR_PERSON_STEPS_M: Final = (0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)
NEAR_ROBOT_STEPS_M: Final = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)


def _depth_names(kind: str) -> tuple[str, ...]:
    lo = (0.0,) + DEPTH_EDGES_M
    hi = DEPTH_EDGES_M + (np.inf,)
    return tuple(f"behind_{kind}_{a:g}_{b:g}m" if np.isfinite(b) else f"behind_{kind}_over_{a:g}m"
                 for a, b in zip(lo, hi))


#: Names of :func:`shadow_features`' rows, in order.
SHADOW_FEATURES: Final = (_depth_names("unexplained") + _depth_names("person") + ("no_return",)
                          + tuple(f"person_within_{s:g}m" for s in NEAR_PERSON_STEPS_M)
                          + tuple(f"robot_within_{s:g}m" for s in NEAR_ROBOT_STEPS_M))


def shadow_features(centres: NDArray, det_pos: NDArray, robot_pos: NDArray, returns: NDArray) -> NDArray:
    """(len(SHADOW_FEATURES), n) float64 indicators of n cells (module docstring).

    Args:
        centres: (n, 2) metres, world: the cells' centres.
        det_pos: (M, 2) metres, world: what the robot believes (detections or tracks).
        robot_pos: (2,) metres, world: the scan's origin.
        returns: (n,) metres: each cell's :attr:`socialfg.types.BlindSpotGrid.shadow_range`.
    """
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    rel = c - np.asarray(robot_pos, dtype=np.float64).reshape(1, 2)
    rho = np.hypot(rel[:, 0], rel[:, 1])
    r_ret = np.asarray(returns, dtype=np.float64).reshape(-1)
    returned = np.isfinite(r_ret)
    p = np.asarray(det_pos, dtype=np.float64).reshape(-1, 2)
    if len(p):
        # the return point on the cell's ray: is it a believed person?
        unit = rel / np.maximum(rho, 1e-9)[:, None]
        hit = np.asarray(robot_pos, dtype=np.float64).reshape(1, 2) + np.where(returned, r_ret, 0.0)[:, None] * unit
        at_person = returned & (_nearest_dist(hit, p) < PERSON_RETURN_M)
        d_person = _nearest_dist(c, p)
    else:
        at_person = np.zeros(len(c), dtype=bool)
        d_person = np.full(len(c), np.inf)
    depth_bin = np.searchsorted(np.asarray(DEPTH_EDGES_M), np.where(returned, rho - r_ret, 0.0), side="right")
    nb = len(DEPTH_EDGES_M) + 1
    out = np.zeros((len(SHADOW_FEATURES), len(c)))
    cols = np.arange(len(c))
    unexpl = returned & ~at_person
    out[depth_bin[unexpl], cols[unexpl]] = 1.0
    out[nb + depth_bin[at_person], cols[at_person]] = 1.0
    out[2 * nb] = ~returned
    k = 2 * nb + 1
    for s in NEAR_PERSON_STEPS_M:
        out[k] = d_person < s
        k += 1
    for s in NEAR_ROBOT_STEPS_M:
        out[k] = rho < s
        k += 1
    return out


def near_rows() -> NDArray:
    """Rows of :data:`SHADOW_FEATURES` that ``imputation.shadow_features = "near"`` keeps: the depth
    bins within 1 m behind either kind of return (where the probe's signal is; the deeper bins
    and the distance steps carry a density prior of the training part, which drifts)."""
    nb = len(DEPTH_EDGES_M) + 1
    k = int(np.searchsorted(np.asarray(DEPTH_EDGES_M), 1.0, side="right"))  # bins ending at or before 1 m
    return np.r_[np.arange(k), nb + np.arange(k)]


def squared_distances(a: NDArray, b: NDArray) -> NDArray:
    """(len(a), len(b)) squared distances, |a - b|^2 = |a|^2 - 2 a.b + |b|^2 as one matrix product
    (the (N, M, 2) broadcast was 10x slower), clipped at 0."""
    return np.maximum((a * a).sum(1)[:, None] - 2.0 * (a @ b.T) + (b * b).sum(1)[None, :], 0.0)


def _nearest_dist(a: NDArray, b: NDArray) -> NDArray:
    """(len(a),) distance from each point of ``a`` to the nearest of ``b``."""
    return np.sqrt(squared_distances(a, b).min(axis=1))
