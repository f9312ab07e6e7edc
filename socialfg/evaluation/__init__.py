"""socialfg.evaluation stage."""
