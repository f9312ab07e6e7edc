"""socialfg.sensing stage."""
