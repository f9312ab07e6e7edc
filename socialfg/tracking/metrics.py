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

With ``hota=True`` the scorer also reports HOTA (Luiten et al. 2021, "HOTA: A Higher Order Metric
for Evaluating Multi-Object Tracking", IJCV), computed by TrackEval's ``trackeval.metrics.HOTA``
from per-frame similarity matrices that we build ourselves:

.. math::
    S_{t,ij} = \max\left(0,\ 1 - \frac{\lVert p^{gt}_{t,i} - p^{hyp}_{t,j} \rVert}{d_{max}}\right),
    \qquad
    \mathrm{HOTA}_\alpha = \sqrt{\mathrm{DetA}_\alpha\,\mathrm{AssA}_\alpha},
    \qquad
    \mathrm{HOTA} = \frac{1}{19}\sum_{\alpha \in \{0.05, 0.10, \dots, 0.95\}} \mathrm{HOTA}_\alpha

with :math:`d_{max}` = ``max_dist_m``: a pair at ``max_dist_m`` or farther has similarity 0 and never
matches; at threshold :math:`\alpha` a pair matches only within :math:`(1 - \alpha)\,d_{max}`
(0.475 m at the loosest, 0.025 m at the strictest for 0.5 m). ``deta`` and ``assa`` are likewise
averaged over the 19 thresholds, as in TrackEval's results (so ``hota`` is the mean of the
per-threshold products' square roots, not ``sqrt(deta * assa)``).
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


def _trackeval_hota():
    """``trackeval.metrics.HOTA``, imported on first use (TrackEval's import takes about 0.5 s)."""
    from trackeval.metrics import HOTA

    return HOTA


class MotScorer:
    """Accumulates frames and scores them with ``motmetrics`` (and TrackEval's HOTA on request).

    Args:
        max_dist_m: metres; pairs farther apart never match (for HOTA: similarity 0 at this distance).
        hota: also report ``hota``, ``deta`` and ``assa`` from :meth:`summary`; keeps each frame's
            ids and similarity matrix until then (G x K floats per frame).
    """

    def __init__(self, *, max_dist_m: float = MATCH_RADIUS_M, hota: bool = False) -> None:
        self.max_dist_m = float(max_dist_m)
        self.hota = bool(hota)
        self._acc = _motmetrics().MOTAccumulator(auto_id=True)
        self._n_gt = 0
        self._n_frames = 0
        # Per frame (gt ids, hyp ids, similarity) for HOTA; empty unless ``hota``.
        self._hota_frames: list[tuple[NDArray, NDArray, NDArray]] = []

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
        if self.hota:
            self._hota_frames.append((gi, hi, np.maximum(0.0, 1.0 - d / self.max_dist_m)))
        d[d > self.max_dist_m] = np.nan  # motmetrics: NaN = cannot match
        self._acc.update(gi.tolist(), hi.tolist(), d)
        self._n_gt += len(gi)
        self._n_frames += 1

    def summary(self) -> dict[str, float | int]:
        """The scores so far: ``mota``, ``motp`` (metres), ``idf1``, ``id_switches``; with
        ``hota=True`` also ``hota``, ``deta``, ``assa`` (each the mean over TrackEval's 19 alpha
        thresholds, in [0, 1]).

        Choice: a score that is undefined (MOTA with no ground truth at all, MOTP with no match,
        IDF1 with neither ground truth nor tracks, everything before the first frame) is reported
        as 0.0, never NaN, so JSON summaries stay valid; read it together with the counts. HOTA
        follows TrackEval: 0 without ground truth or without tracks.

        Returns:
            Plain Python ``float`` / ``int`` values.
        """
        if self._n_frames == 0:
            out = {"mota": 0.0, "motp": 0.0, "idf1": 0.0, "id_switches": 0}
            if self.hota:
                out.update(hota=0.0, deta=0.0, assa=0.0)
            return out
        mh = _motmetrics().metrics.create()
        df = mh.compute(self._acc, metrics=["mota", "motp", "idf1", "num_switches"], name="all")
        row = df.loc["all"]

        def clean(v) -> float:
            v = float(v)
            return v if math.isfinite(v) else 0.0

        mota = clean(row["mota"]) if self._n_gt else 0.0
        out = {"mota": mota, "motp": clean(row["motp"]), "idf1": clean(row["idf1"]),
               "id_switches": int(row["num_switches"])}
        if self.hota:
            out.update({k: clean(v) for k, v in self._hota_scores().items()})
        return out

    def _hota_scores(self) -> dict[str, float]:
        """``hota``, ``deta``, ``assa`` over all frames so far, from ``trackeval.metrics.HOTA``.

        TrackEval wants ids as contiguous indices ``0 .. n-1`` over the whole sequence (it uses
        them to index its count matrices), so gt ids and track ids are each remapped through their
        sorted unique values. Its ``eval_sequence`` prints nothing unless TrackEval's timing flag
        (``trackeval._timing.DO_TIMING``, off by default) is set.
        """
        gt_ids = [g for g, _, _ in self._hota_frames]
        hyp_ids = [h for _, h, _ in self._hota_frames]
        gt_all = np.unique(np.concatenate(gt_ids))
        hyp_all = np.unique(np.concatenate(hyp_ids))
        data = {
            "num_timesteps": len(self._hota_frames),
            "num_gt_ids": len(gt_all),
            "num_tracker_ids": len(hyp_all),
            "num_gt_dets": int(sum(len(g) for g in gt_ids)),
            "num_tracker_dets": int(sum(len(h) for h in hyp_ids)),
            "gt_ids": [np.searchsorted(gt_all, g) for g in gt_ids],
            "tracker_ids": [np.searchsorted(hyp_all, h) for h in hyp_ids],
            "similarity_scores": [s for _, _, s in self._hota_frames],
        }
        res = _trackeval_hota()().eval_sequence(data)
        return {"hota": float(np.mean(res["HOTA"])), "deta": float(np.mean(res["DetA"])),
                "assa": float(np.mean(res["AssA"]))}
