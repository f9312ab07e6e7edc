r"""CLEAR-MOT and identity metrics of tracks against ground truth, through ``motmetrics``.

Per frame, ground-truth people and hypotheses (tracks) are compared by Euclidean distance in the
world frame (metres); a pair farther apart than ``max_dist_m`` (0.5 m, the issue's threshold) can
not match. ``motmetrics`` then does the CLEAR-MOT matching (Bernardin and Stiefelhagen 2008) and
the identity matching (Ristani et al. 2016):

.. math::
    \mathrm{MOTA} = 1 - \frac{\sum_t (\mathrm{FN}_t + \mathrm{FP}_t + \mathrm{IDSW}_t)}{\sum_t \mathrm{GT}_t},
    \qquad
    \mathrm{MOTP} = \frac{\sum_{t,i} d_{t,i}}{\sum_t c_t}\ \text{(metres)},
    \qquad
    \mathrm{IDF1} = \frac{2\,\mathrm{IDTP}}{2\,\mathrm{IDTP} + \mathrm{IDFP} + \mathrm{IDFN}}

MOTP is the mean distance of the matched pairs, in metres, because we hand ``motmetrics`` plain
(not squared) Euclidean distances: lower is better.
"""
from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray

from socialfg.errors import ShapeError

logger = logging.getLogger(__name__)

#: Match threshold between a person and a track, metres (the issue: 0.5 m).
MATCH_RADIUS_M = 0.5


def _motmetrics():
    """``motmetrics``, imported on first use: it pulls in pandas (about 0.5 s)."""
    import motmetrics

    return motmetrics


def _ids_pos(name: str, ids: NDArray, pos: NDArray) -> tuple[NDArray, NDArray]:
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    if len(ids) != len(pos):
        raise ShapeError(f"MotScorer.add_frame: {name} has {len(ids)} ids but {len(pos)} positions")
    if not np.all(np.isfinite(pos)):
        raise ShapeError(f"MotScorer.add_frame: {name} positions contain NaN or inf")
    if len(np.unique(ids)) != len(ids):
        raise ShapeError(f"MotScorer.add_frame: {name} ids are not unique within the frame")
    return ids, pos


class MotScorer:
    """Accumulates frames and scores them with ``motmetrics``.

    Args:
        max_dist_m: metres; pairs farther apart never match.
    """

    def __init__(self, *, max_dist_m: float = MATCH_RADIUS_M) -> None:
        self.max_dist_m = float(max_dist_m)
        self._acc = _motmetrics().MOTAccumulator(auto_id=True)
        self._n_gt = 0
        self._n_frames = 0

    @property
    def n_frames(self) -> int:
        return self._n_frames

    def add_frame(self, gt_ids: NDArray, gt_pos: NDArray, hyp_ids: NDArray, hyp_pos: NDArray) -> None:
        """Add one frame (either side may be empty).

        Args:
            gt_ids: (G,) int64 true person ids.
            gt_pos: (G, 2) float64, metres, world frame.
            hyp_ids: (K,) int64 track ids.
            hyp_pos: (K, 2) float64, metres, world frame.
        Raises:
            ShapeError: mismatched lengths, non-finite positions or repeated ids in a frame.
        """
        gi, gp = _ids_pos("gt", gt_ids, gt_pos)
        hi, hp = _ids_pos("hyp", hyp_ids, hyp_pos)
        d = np.linalg.norm(gp[:, None, :] - hp[None, :, :], axis=-1)
        d[d > self.max_dist_m] = np.nan  # motmetrics: NaN = cannot match
        self._acc.update(gi.tolist(), hi.tolist(), d)
        self._n_gt += len(gi)
        self._n_frames += 1

    def summary(self) -> dict[str, float | int]:
        """The scores so far: ``mota``, ``motp`` (metres), ``idf1``, ``id_switches``.

        Choice: a score that is undefined (MOTA with no ground truth at all, MOTP with no match,
        IDF1 with neither ground truth nor tracks, everything before the first frame) is reported
        as 0.0, never NaN, so JSON summaries stay valid; read it together with the counts.

        Returns:
            Plain Python ``float`` / ``int`` values.
        """
        if self._n_frames == 0:
            return {"mota": 0.0, "motp": 0.0, "idf1": 0.0, "id_switches": 0}
        mh = _motmetrics().metrics.create()
        df = mh.compute(self._acc, metrics=["mota", "motp", "idf1", "num_switches"], name="all")
        row = df.loc["all"]

        def clean(v) -> float:
            v = float(v)
            return v if math.isfinite(v) else 0.0

        mota = clean(row["mota"]) if self._n_gt else 0.0
        return {"mota": mota, "motp": clean(row["motp"]), "idf1": clean(row["idf1"]),
                "id_switches": int(row["num_switches"])}
