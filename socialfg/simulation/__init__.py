"""socialfg.simulation: a dataset pedestrian replaced by a simulated robot, as a source of scans for
the robot pipeline, its ground truth kept apart for the evaluation (paper §Real Crowd + Simulated
Robot)."""
from socialfg.simulation.robot import (
                                       FrameObservation,
                                       PerceptionRecord,
                                       eval_frames,
                                       history_len,
                                       robot_frames,
                                       sample_period_s,
)

__all__ = ["FrameObservation", "PerceptionRecord", "eval_frames", "history_len", "robot_frames", "sample_period_s"]
