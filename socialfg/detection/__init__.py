"""socialfg.detection stage."""
