"""socialfg.imputation stage."""
