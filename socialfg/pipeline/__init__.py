"""socialfg.pipeline: the robot side (everything a real robot runs), with no ground truth.

:class:`RobotPipeline` takes scans one at a time (detector -> trackers -> beliefs and tie classes);
:mod:`~socialfg.pipeline.frame` imputes at one perceived scan (communities, q, Algorithm 1, graph
refinement); :mod:`~socialfg.pipeline.recording` runs a whole recording, with the offline smoother
of :mod:`~socialfg.pipeline.smoother`. Sources feed it (a simulated robot of
:mod:`socialfg.simulation`, a bag of :mod:`socialfg.io.bags`); the evaluation scores what it returns.
"""
from socialfg.pipeline.frame import fg_frame, impute_frame, tie_lookup, with_belief
from socialfg.pipeline.robot import (
                                     Belief,
                                     PerceivedFrame,
                                     RobotPipeline,
                                     ScanInput,
                                     above_threshold,
                                     belief_from_history,
                                     tracks_as_detections,
)

__all__ = ["Belief", "PerceivedFrame", "RobotPipeline", "ScanInput", "above_threshold", "belief_from_history",
           "fg_frame", "impute_frame", "tie_lookup", "tracks_as_detections", "with_belief"]
