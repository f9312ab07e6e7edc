"""socialfg.plotting stage."""
