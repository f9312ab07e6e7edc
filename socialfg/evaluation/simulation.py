"""Moved: the simulated robot is :mod:`socialfg.simulation`, the robot side :mod:`socialfg.pipeline`.
These names stay importable from here for one release."""
from socialfg.pipeline.robot import Belief, tracks_as_detections  # noqa: F401
from socialfg.simulation.robot import FrameObservation, PerceptionRecord, robot_frames, sample_period_s  # noqa: F401
