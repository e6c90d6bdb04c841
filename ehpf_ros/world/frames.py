"""
Planar rigid transforms (x [m], y [m], yaw [rad], REP 103) and a scan seen from the robot's base.

A transform ``a`` is the pose of a child frame in its parent frame; :func:`compose` chains them
(``compose(odom_from_base, base_from_laser)`` is the laser's pose in odom) and :func:`inverse`
turns one round. :func:`scan_in_base_frame` re-expresses a scan taken by a sensor mounted off
the base's centre as seen from that centre, which is where the planner's disk robot is.
"""

from __future__ import annotations

import math

import numpy as np

from ehpf_ros.world.model import Sensor, wrap_angle
from ehpf_ros.world.scan import usable_ranges

IDENTITY = (0.0, 0.0, 0.0)
FULL_CIRCLE_SLACK_RAD = 1e-4  # [rad] a scan spanning 2 pi less this is a full circle
SAME_FOV_RAD = 1e-4  # [rad] a field of view this close to the world file's is the same one


def compose(a, b) -> np.ndarray:
    """Return the transform a then b: b's pose given in a's child frame, put in a's parent."""
    ax, ay, ayaw = (float(v) for v in a)
    bx, by, byaw = (float(v) for v in b)
    c, s = math.cos(ayaw), math.sin(ayaw)
    return np.array([ax + c * bx - s * by, ay + s * bx + c * by, float(wrap_angle(ayaw + byaw))])


def inverse(a) -> np.ndarray:
    """Return the transform that undoes a (parent and child swapped)."""
    ax, ay, ayaw = (float(v) for v in a)
    c, s = math.cos(ayaw), math.sin(ayaw)
    return np.array([-c * ax - s * ay, s * ax - c * ay, float(wrap_angle(-ayaw))])


def scan_in_base_frame(angles: np.ndarray, ranges: np.ndarray, mount,
                       range_max: float) -> tuple[np.ndarray, np.ndarray, float]:
    """
    Return a scan of a sensor at ``mount`` (its pose in the base frame) as seen from the base.

    ``angles`` [rad] are in the sensor's frame, ``ranges`` cleaned REP 117 ranges [m] up to
    ``range_max``. Returns the beams' angles and ranges from the base's origin and the range
    [m] within which that view is complete: ``range_max`` less the sensor's offset, so that
    every point nearer the base than that lay within the sensor's range. A return keeps its
    point; a beam without one (inf) or invalid (NaN) keeps that meaning, along the bearing of
    its far end. With the sensor at the base's origin only the yaw is added, exactly.
    """
    angles = np.asarray(angles, dtype=float) + float(mount[2])
    ranges = np.asarray(ranges, dtype=float)
    offset = np.array([float(mount[0]), float(mount[1])])
    if not offset.any():
        return angles, ranges.copy(), float(range_max)
    reach = np.where(np.isfinite(ranges), ranges, range_max)
    points = offset + reach[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    base_ranges = np.where(np.isfinite(ranges), np.hypot(points[:, 0], points[:, 1]), ranges)
    return (np.arctan2(points[:, 1], points[:, 0]), base_ranges,
            float(range_max - np.hypot(*offset)))


def sensor_of_scan(world_sensor: Sensor, increment_rad: float, beams: int, range_max_m: float,
                   mount=IDENTITY) -> Sensor:
    """
    Return the sensor the planner should assume: the world file's, as the scans show it.

    The field of view runs from the scan's first beam to its last, ``beams`` of them
    ``increment_rad`` apart (a full circle when they go all round, within
    :data:`FULL_CIRCLE_SLACK_RAD`); the range is the smaller of the world file's and the scan's
    ``range_max_m``, less the mount's offset from the base (:func:`scan_in_base_frame`). A field
    of view within :data:`SAME_FOV_RAD` of the world file's is the world file's, exactly.
    """
    increment = abs(float(increment_rad))
    if beams * increment >= 2.0 * math.pi - FULL_CIRCLE_SLACK_RAD:
        fov = 2.0 * math.pi
    else:
        fov = max(beams - 1, 0) * increment
    if abs(fov - world_sensor.fov_rad) <= SAME_FOV_RAD:
        fov = world_sensor.fov_rad
    range_m = min(world_sensor.range_m, float(range_max_m)) - math.hypot(float(mount[0]),
                                                                         float(mount[1]))
    return Sensor(range_m=range_m, fov_rad=fov, beams=int(beams))


def scan_at_base(angles: np.ndarray, ranges: np.ndarray, range_limits: tuple[float, float],
                 increment_rad: float, mount, world_sensor: Sensor,
                 robot_radius_m: float, noise_std_m: float = -1.0
                 ) -> tuple[np.ndarray, np.ndarray, Sensor, float]:
    """
    Return a scan's beam angles and ranges as seen from the base, the sensor, the range noise.

    The scan's own geometry (``angles`` [rad] in its frame, ``range_limits`` (min, max) [m]),
    cleaned (REP 117) within the smaller of its range and the world file's, smoothed for
    ``noise_std_m`` [m] of range noise (negative: the noise read from the scan), short runs of
    invalid beams between close returns filled in (:func:`usable_ranges`, gaps up to the
    robot's diameter), then moved to the base frame by the sensor's ``mount``
    (:func:`scan_in_base_frame`); the sensor is :func:`sensor_of_scan`'s, the noise [m] that
    of the ranges as the scan gave them.
    """
    ranges, sensor_range, noise = usable_ranges(angles, ranges, range_limits,
                                                world_sensor.range_m, 2.0 * robot_radius_m,
                                                noise_std_m)
    angles, ranges, _ = scan_in_base_frame(angles, ranges, mount, sensor_range)
    sensor = sensor_of_scan(world_sensor, increment_rad, len(ranges), range_limits[1], mount)
    return angles, ranges, sensor, noise
