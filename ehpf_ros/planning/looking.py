"""
Turning on the spot: to look elsewhere with a narrow sensor, or to face a new segment.

Pure pursuit drives off with a heading error up to the controller's turn-in-place angle, on an
arc that bulges beside the segment by up to r (1 - cos e), r = l / (2 sin e) for the look-ahead
l (7 cm at 50 degrees, 0.3 m): into the wall margin beside a door. Turned to within
``align_rad`` first (10 degrees), it stays below 1.5 cm. Along a route the bound is wider
(``route_align_rad``, 20 degrees): its segments continue one another along the evolved route,
and a turn on the spot at every slight joint would make the robot wander about the route.
"""

from __future__ import annotations

import math

import numpy as np

from ehpf_ros.planning.control import lookahead_point
from ehpf_ros.world.model import wrap_angle

TURN_TOLERANCE_RAD = 0.1  # [rad] a turn to look elsewhere (narrow sensors) is done this close


def turn_command(target_yaw: float, yaw: float, max_angular_radps: float) -> tuple[float, float]:
    """Return the command (0, +-max rate) that turns on the spot from ``yaw`` towards a yaw."""
    return (0.0, math.copysign(max_angular_radps, wrap_angle(target_yaw - yaw)))


def facing(target_yaw: float, yaw: float) -> bool:
    """Whether ``yaw`` is within :data:`TURN_TOLERANCE_RAD` of ``target_yaw`` [rad]."""
    return abs(wrap_angle(target_yaw - yaw)) <= TURN_TOLERANCE_RAD


def alignment_bearing(segment: np.ndarray, pose, align_rad: float | None,
                      lookahead_m: float) -> float | None:
    """
    Return the bearing [rad] to turn to before driving ``segment``, None to drive off at once.

    The bearing is that of pure pursuit's first look-ahead point; it is turned to when it lies
    more than ``align_rad`` off the heading (never, for None).
    """
    if align_rad is None:
        return None
    ahead = lookahead_point(segment, 0, segment[0], lookahead_m)
    offset = ahead - np.asarray(pose[:2], dtype=float)
    if np.hypot(*offset) < 1e-9:
        return None
    bearing = math.atan2(offset[1], offset[0])
    if abs(wrap_angle(bearing - pose[2])) <= align_rad:
        return None
    return bearing
