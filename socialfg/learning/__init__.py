"""socialfg.learning: the social model fitted on training data only, saved with its provenance."""
from socialfg.learning.model import (
                                     config_hash,
                                     default_calibration,
                                     for_methods,
                                     learn_model,
                                     learn_pooled_model,
                                     provenance,
                                     with_scene_walkable,
)

__all__ = ["config_hash", "default_calibration", "for_methods", "learn_model", "learn_pooled_model", "provenance",
           "with_scene_walkable"]
