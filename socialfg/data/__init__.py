"""socialfg.data stage."""
