"""socialfg.ties stage."""
