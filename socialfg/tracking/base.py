r"""The tracker interface: detections of one scan in, the current tracks out.

A tracker is a recursive Bayesian filter over a set of targets. Each :meth:`Tracker.step` runs

1. prediction of every track to the scan time, :math:`p(s_t \mid Z_{1:t-1})`;
2. data association of the scan's detections to the predicted tracks;
3. the measurement update of the matched tracks, :math:`p(s_t \mid Z_{1:t})`;
4. track management: birth from unmatched detections, confirmation, coasting and deletion.

The state lives on the tracker object and advances only through explicit ``step`` calls (no
iterator pulling from a detector). Implementations: :class:`socialfg.tracking.VanillaMOT`.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

from socialfg.types import BlindSpotGrid, Detections, Tracks


@runtime_checkable
class Tracker(Protocol):
    """A multi-target tracker advanced one scan at a time."""

    def reset(self) -> None:
        """Forget every track (the next ``step`` starts from scratch; ids restart too)."""
        ...

    def step(self, detections: Detections, *, t: float, blind: BlindSpotGrid | None = None) -> Tracks:
        """Advance to time ``t`` (seconds) with the scan's detections and return the tracks.

        Args:
            detections: the scan's detections, world frame.
            t: seconds; strictly after the previous step's ``t``.
            blind: what the scan saw around the robot, for deleting tracks that should be seen.
        Returns:
            The published tracks at ``t``.
        """
        ...
