"""socialfg.data: loaders for the crowd datasets, obstacles, resampling and the temporal split.

Every loader returns :class:`~socialfg.types.Trajectories` (metres, m/s, sorted by (frame, id),
``t = frame / fps``) and raises :class:`~socialfg.errors.DataFormatError` naming file, line and
field for a bad file; :func:`load_scene` adds the obstacles and returns a
:class:`~socialfg.types.Scene`.
"""
from socialfg.data.csv import load_csv
from socialfg.data.eth import load_eth
from socialfg.data.formats import FORMATS, detect_format, load_scene, resolve_path, scene_name
from socialfg.data.hermes import corridor_width_m, hermes_walls, load_hermes
from socialfg.data.kinematics import finite_difference_velocity, resample
from socialfg.data.obstacles import load_map_xml
from socialfg.data.sdd import load_sdd
from socialfg.data.split import (eligible_agents, evaluation_part, nested_tuning_split, protocol_split, split_frame,
                                 temporal_split, training_part, validation_part)
from socialfg.data.ucy import apply_homography, load_homography, load_ucy

__all__ = [
    "FORMATS", "apply_homography", "corridor_width_m", "detect_format", "finite_difference_velocity",
    "hermes_walls", "load_csv", "load_eth", "load_hermes", "load_homography", "load_map_xml", "load_scene",
    "load_sdd", "load_ucy", "resample", "resolve_path", "scene_name", "split_frame", "temporal_split", "eligible_agents",
    "protocol_split", "nested_tuning_split", "training_part", "validation_part", "evaluation_part",
]
