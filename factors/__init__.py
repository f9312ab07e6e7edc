"""GTSAM factors of socialfg (installed as ``socialfg.factors``). Populated by the factor-graph issue."""
