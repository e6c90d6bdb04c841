"""Pure pursuit: the robot follows paths, stops at their ends, and keeps to its limits."""

import math

import numpy as np
import pytest

from ehpf_ros.planning.control import ControllerConfig, project_onto_path, track
from ehpf_ros.world.model import wrap_angle

DT = 0.05  # [s]


def _drive(path, pose, clearance=1.0, config=ControllerConfig(), steps=2000):
    """Integrate the unicycle under the controller; return the trace and the last command."""
    x, y, yaw = pose
    progress, trace = 0, [(x, y)]
    for _ in range(steps):
        command = track((x, y, yaw), path, progress, clearance, config)
        progress = command.progress
        assert abs(command.linear_mps) <= config.max_linear_mps + 1e-9
        assert abs(command.angular_radps) <= config.max_angular_radps + 1e-9
        if command.done:
            return np.array(trace), command
        x += command.linear_mps * math.cos(yaw) * DT
        y += command.linear_mps * math.sin(yaw) * DT
        yaw = wrap_angle(yaw + command.angular_radps * DT)
        trace.append((x, y))
    return np.array(trace), command


def _distance_to_polyline(points, path):
    def to_segment(p, a, b):
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return np.linalg.norm(p - (a + t * (b - a)))
    return np.array([min(to_segment(p, a, b) for a, b in zip(path[:-1], path[1:]))
                     for p in points])


def test_wrap_angle_range():
    """Angles wrap into [-pi, pi)."""
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-0.5) == pytest.approx(-0.5)


def test_straight_path_is_followed_to_its_end():
    """On a straight 2 m path the robot ends within the stop distance, never far off the line."""
    path = np.array([[0.0, 0.0], [2.0, 0.0]])
    trace, command = _drive(path, (0.0, 0.0, 0.0))
    assert command.done
    assert np.linalg.norm(trace[-1] - path[-1]) <= ControllerConfig().stop_distance_m + 0.03
    assert np.abs(trace[:, 1]).max() < 1e-9
    length = np.linalg.norm(np.diff(trace, axis=0), axis=1).sum()
    assert length == pytest.approx(2.0, abs=0.06)


def test_corner_is_followed_closely():
    """An L-shaped path is tracked within a few centimetres of the corner cut."""
    path = np.array([[0.0, 0.0], [1.5, 0.0], [1.5, 1.5]])
    trace, command = _drive(path, (0.0, 0.0, 0.0))
    assert command.done
    assert _distance_to_polyline(trace, path).max() < 0.12


def test_heading_away_turns_in_place_first():
    """With the path behind it the robot turns on the spot before moving."""
    path = np.array([[0.0, 0.0], [-1.0, 0.0]])
    command = track((0.0, 0.0, 0.0), path, 0, 1.0)
    assert command.linear_mps == 0.0
    assert abs(command.angular_radps) > 0.0


def test_speed_shrinks_near_obstacles():
    """Less clearance, less speed; never below the configured fraction."""
    config = ControllerConfig()
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    fast = track((0.0, 0.0, 0.0), path, 0, 1.0, config).linear_mps
    slow = track((0.0, 0.0, 0.0), path, 0, 0.05, config).linear_mps
    assert fast == pytest.approx(config.max_linear_mps)
    assert slow == pytest.approx(config.max_linear_mps * config.min_speed_fraction)


def test_progress_does_not_jump_to_a_later_pass():
    """On a path that doubles back near itself, progress stays on the first pass."""
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.2], [0.0, 0.2]])
    index, _, remaining = project_onto_path(np.array([0.5, 0.15]), path, 0, window=1)
    assert index == 0
    assert remaining == pytest.approx(2.5 + 0.2 + 3.0, abs=0.01)
