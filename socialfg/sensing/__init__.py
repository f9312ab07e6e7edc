"""socialfg.sensing: the simulated robot, its LiDAR, what it could see, and occlusion severity.

Pipeline stage 2 (data -> **sensing** -> detection): :func:`robot_path` replaces a pedestrian by
the robot, :func:`body_circles` + :func:`simulate_scan` give a :class:`~socialfg.types.Scan`,
:func:`blind_spot_grid` the visibility map p(v(x)=0), :func:`person_visibility` each person's
visible ray fraction, and :func:`occlusion_classes` / :func:`scene_occlusion` the paper's
occlusion-severity statistics. :func:`clutter_layout` adds static clutter to a scene and
:func:`scan_statistics` compares simulated with real scans.
"""
from socialfg.sensing.clutter import ClutterLayout, clutter_layout
from socialfg.sensing.lidar import body_circles, scan_angles, simulate_scan
from socialfg.sensing.replay import ScanFrame, scan_frames
from socialfg.sensing.robot import crowd_without, robot_path, smooth_velocity
from socialfg.sensing.severity import OCCLUSION_CLASSES, occlusion_classes, scene_occlusion
from socialfg.sensing.statistics import ScanStatistics, scan_statistics
from socialfg.sensing.visibility import BlindSpotMapper, blind_spot_grid, local_grid, person_visibility

__all__ = [
    "OCCLUSION_CLASSES",
    "BlindSpotMapper",
    "ClutterLayout",
    "ScanStatistics",
    "ScanFrame",
    "scan_frames",
    "blind_spot_grid",
    "body_circles",
    "clutter_layout",
    "crowd_without",
    "local_grid",
    "occlusion_classes",
    "person_visibility",
    "robot_path",
    "scan_angles",
    "scan_statistics",
    "scene_occlusion",
    "simulate_scan",
    "smooth_velocity",
]
