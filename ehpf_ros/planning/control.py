"""
Path tracking for the disk robot: pure pursuit along a polyline, within speed limits.

Poses are (x [m], y [m], yaw [rad]) in the odom (= world) frame; commands are the unicycle's
forward speed v [m/s] and yaw rate w [rad/s] (REP 103). The controller is a pure function of
the pose, the path and the progress made so far, so that a replayed run gives the same commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehpf_ros.world.model import wrap_angle


@dataclass(frozen=True)
class ControllerConfig:
    """Limits and gains of the tracking controller."""

    max_linear_mps: float = 0.5  # [m/s]
    max_angular_radps: float = 1.5  # [rad/s]
    lookahead_m: float = 0.3  # [m], pure pursuit look-ahead distance
    turn_in_place_rad: float = math.radians(50.0)  # heading error above which v = 0
    slow_clearance_m: float = 0.3  # [m], robot edge to nearest return below which v shrinks
    min_speed_fraction: float = 0.3  # fraction of max speed kept when brushing obstacles
    stop_distance_m: float = 0.05  # [m], end of path counts as reached within this
    approach_gain_per_s: float = 1.5  # [1/s], v <= gain * remaining distance near the end
    heading_gain: float = 2.5  # [1/s], w = gain * heading error when turning in place


@dataclass(frozen=True)
class Command:
    """One control output: speeds, the progress index along the path, what is left of it."""

    linear_mps: float
    angular_radps: float
    progress: int  # index of the path vertex the robot has passed
    remaining_m: float  # path length from the robot's projection to the end
    done: bool  # the end of the path is reached


def project_onto_path(xy: np.ndarray, path: np.ndarray, start: int = 0,
                      window: int = 40) -> tuple[int, np.ndarray, float]:
    """
    Return (vertex index, foot point, remaining length) of the closest point of ``path``.

    Only segments from ``start`` to ``start + window`` are searched, so the progress along a
    path that doubles back on itself never jumps ahead to a later pass near the robot.
    """
    path = np.asarray(path, dtype=float)
    if len(path) == 1:
        return 0, path[0], 0.0
    stop = min(len(path) - 1, start + window)
    a, b = path[start:stop], path[start + 1:stop + 1]
    ab = b - a
    length2 = np.maximum(np.einsum('ij,ij->i', ab, ab), 1e-18)
    t = np.clip(np.einsum('ij,ij->i', xy - a, ab) / length2, 0.0, 1.0)
    feet = a + t[:, None] * ab
    k = int(np.argmin(np.linalg.norm(feet - xy, axis=1)))
    index = start + k
    seg_lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    remaining = float(np.linalg.norm(path[index + 1] - feet[k]) + seg_lengths[index + 1:].sum())
    return index, feet[k], remaining


def lookahead_point(path: np.ndarray, index: int, foot: np.ndarray, distance: float) -> np.ndarray:
    """Return the point ``distance`` further along ``path`` than ``foot`` on segment ``index``."""
    point, left = foot, distance
    for j in range(index + 1, len(path)):
        step = float(np.linalg.norm(path[j] - point))
        if step >= left:
            return point + (path[j] - point) * (left / max(step, 1e-12))
        left -= step
        point = path[j]
    return np.asarray(path[-1], dtype=float)


def track(pose, path: np.ndarray, progress: int, clearance_m: float,
          config: ControllerConfig = ControllerConfig()) -> Command:
    """
    Compute the unicycle command that follows ``path`` from ``pose`` (pure pursuit).

    The speed is limited by the configured maximum, by the distance left (so that the robot
    stops at the end instead of overshooting it), and by ``clearance_m``, the distance from the
    robot's edge to the nearest sensed obstacle (slower near walls). A heading error larger than
    ``turn_in_place_rad`` makes the robot turn on the spot first.
    """
    path = np.asarray(path, dtype=float)
    x, y, yaw = pose
    xy = np.array([x, y])
    index, foot, remaining = project_onto_path(xy, path, progress)
    to_end = float(np.linalg.norm(path[-1] - xy))
    at_last_vertex = index >= len(path) - 2 and remaining <= 1e-9
    if to_end <= config.stop_distance_m or (at_last_vertex
                                            and to_end <= 2 * config.stop_distance_m):
        return Command(0.0, 0.0, index, 0.0, True)
    target = lookahead_point(path, index, foot, config.lookahead_m)
    if np.linalg.norm(target - xy) < 1e-9:
        target = path[-1]
    bearing = math.atan2(target[1] - y, target[0] - x)
    error = wrap_angle(bearing - yaw)
    if abs(error) > config.turn_in_place_rad:
        w = float(np.clip(config.heading_gain * error, -config.max_angular_radps,
                          config.max_angular_radps))
        return Command(0.0, w, index, remaining, False)

    slow = np.clip(clearance_m / config.slow_clearance_m, config.min_speed_fraction, 1.0)
    v = min(config.max_linear_mps * slow,
            config.approach_gain_per_s * max(remaining, to_end) + 0.02)
    # Pure pursuit: the arc through the look-ahead point has curvature 2 sin(error) / distance.
    distance = float(np.linalg.norm(target - xy))
    curvature = 2.0 * math.sin(error) / max(distance, 1e-6)
    w = v * curvature
    if abs(w) > config.max_angular_radps:
        # Keep the arc: slow down rather than leave the path.
        v *= config.max_angular_radps / abs(w)
        w = math.copysign(config.max_angular_radps, w)
    return Command(float(v), float(w), index, remaining, False)
