"""socialfg: impute the people a robot's LiDAR cannot see, from social ties learned on real crowds.

Pipeline (one subpackage per stage): ``data`` -> ``sensing`` -> ``detection`` -> ``ties`` ->
``imputation`` -> ``evaluation``; ``plotting`` is the only matplotlib user.
"""
__version__ = "0.1.0"
