"""Small graphs of built-in gtsam factors, seeded."""
from __future__ import annotations

import gtsam
import numpy as np
import pytest

from socialfg.graph.keys import x_key


def pose2_loop(n: int, *, rng: np.random.Generator) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """A robot driving a circle of ``n`` poses with noisy odometry and one loop closure, and a bad
    initial guess (odometry integrated with large heading errors): truly nonlinear."""
    prior_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.1, 0.1, 0.05]))  # m, m, rad
    odometry_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.2, 0.2, 0.1]))  # m, m, rad
    step = gtsam.Pose2(1.0, 0.0, 2 * np.pi / n)
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose2(x_key(0, 0), gtsam.Pose2(), prior_noise))
    for i in range(n - 1):
        meas = step.compose(gtsam.Pose2(*rng.normal(0.0, [0.05, 0.05, 0.02])))
        graph.add(gtsam.BetweenFactorPose2(x_key(0, i), x_key(0, i + 1), meas, odometry_noise))
    graph.add(gtsam.BetweenFactorPose2(x_key(0, n - 1), x_key(0, 0), step, odometry_noise))
    initial = gtsam.Values()
    pose = gtsam.Pose2()
    for i in range(n):
        initial.insert(x_key(0, i), pose)
        pose = pose.compose(gtsam.Pose2(1.0 + rng.normal(0, 0.3), rng.normal(0, 0.3), 2 * np.pi / n + rng.normal(0, 0.3)))
    return graph, initial


@pytest.fixture
def loop_graph() -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    return pose2_loop(20, rng=np.random.default_rng(4))
