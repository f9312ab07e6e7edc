"""Settings of the factor-graph stage: :class:`socialfg.config.GraphConfig` (``Config.graph``)."""
from socialfg.config import GRAPH_ROBUST_CHOICES as ROBUST_CHOICES
from socialfg.config import GraphConfig

__all__ = ["GraphConfig", "ROBUST_CHOICES"]
