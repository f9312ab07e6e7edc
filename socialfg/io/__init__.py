"""Sources and sinks of the robot pipeline: ROS bags in and out (:mod:`socialfg.io.bags`), result
writers (:mod:`socialfg.io.writers`), PedPy export (:mod:`socialfg.io.pedpy`)."""
