"""Tests of frames.py: planar transforms and a scan seen from the robot's base."""

import math

import numpy as np
import pytest

from ehpf_ros.world.frames import (compose, inverse, scan_at_base, scan_in_base_frame,
                                   sensor_of_scan)
from ehpf_ros.world.model import Sensor


def test_compose_and_inverse():
    """A transform then its inverse moves nothing; composition rotates the second one."""
    a = np.array([1.0, 2.0, math.pi / 2])
    b = np.array([0.5, 0.0, 0.25])
    assert compose(a, b) == pytest.approx([1.0, 2.5, math.pi / 2 + 0.25])
    assert compose(a, inverse(a)) == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert compose(inverse(a), compose(a, b)) == pytest.approx(b)


def test_a_sensor_at_the_centre_only_turns_its_angles():
    """No offset: the ranges and range stay, the mount's yaw is added to every angle."""
    angles = np.linspace(-1.0, 1.0, 5)
    ranges = np.array([1.0, np.inf, np.nan, 0.5, 2.0])
    base_angles, base_ranges, range_m = scan_in_base_frame(angles, ranges, (0.0, 0.0, math.pi),
                                                           3.0)
    assert base_angles == pytest.approx(angles + math.pi)
    assert np.array_equal(base_ranges, ranges, equal_nan=True) and range_m == 3.0


def test_an_offset_sensor_keeps_its_points_and_loses_range():
    """Returns land where they were; inf and NaN keep their meaning; the range shrinks."""
    mount = (0.1, -0.05, 0.3)
    angles = np.radians(np.arange(0.0, 360.0, 30.0))
    ranges = np.array([1.0, 0.4, np.inf, 2.0, np.nan, 0.8, 1.2, np.inf, 0.3, 1.5, 0.9, 2.5])
    base_angles, base_ranges, range_m = scan_in_base_frame(angles, ranges, mount, 3.0)
    hit = np.isfinite(ranges)
    laser_points = ranges[hit, None] * np.stack([np.cos(angles[hit]), np.sin(angles[hit])], -1)
    in_base = np.array([compose(mount, (x, y, 0.0))[:2] for x, y in laser_points])
    seen = base_ranges[hit, None] * np.stack([np.cos(base_angles[hit]),
                                              np.sin(base_angles[hit])], -1)
    assert seen == pytest.approx(in_base)
    assert np.isposinf(base_ranges[[2, 7]]).all() and np.isnan(base_ranges[4])
    assert range_m == pytest.approx(3.0 - math.hypot(0.1, 0.05))


def test_the_sensor_assumed_follows_the_scan():
    """Float32 increments still make the world's full circle and half circle, exactly."""
    world = Sensor(range_m=1.5, fov_rad=2.0 * math.pi, beams=360)
    increment = float(np.float32(2.0 * math.pi / 360))
    assert sensor_of_scan(world, increment, 360, 1.5) == world
    assert sensor_of_scan(world, increment, 360, 12.0) == world  # a longer range: the world's
    shorter = sensor_of_scan(world, increment, 720, 1.0, mount=(0.06, 0.08, 0.0))
    assert shorter.range_m == pytest.approx(0.9) and shorter.beams == 720
    half = Sensor(range_m=3.0, fov_rad=math.pi, beams=181)
    assert sensor_of_scan(half, float(np.float32(math.pi / 180)), 181, 3.0) == half
    narrow = sensor_of_scan(half, math.radians(0.5), 241, 3.0)  # a 120 degree laser
    assert narrow.fov_rad == pytest.approx(math.radians(120.0)) and not narrow.full_circle


def test_a_noisy_scan_at_the_base_is_smoothed_for_the_noise_read_or_given():
    """What the planner node passes on: scan_noise_std_m -1 reads the noise, 0 keeps it."""
    sensor = Sensor(range_m=3.0, fov_rad=2.0 * math.pi, beams=360)
    angles = np.arange(360) * sensor.increment_rad - math.pi
    with np.errstate(divide='ignore'):
        wall = np.where(np.cos(angles) > 0.2, 1.0 / np.cos(angles), np.inf)  # x = 1 m ahead
    wall[wall > 3.0] = np.inf
    rng = np.random.default_rng(0)
    noisy = np.where(np.isfinite(wall), wall + rng.normal(0.0, 0.04, 360), wall)
    errors = {}
    for setting in (-1.0, 0.0, 0.04):
        _, ranges, _, noise = scan_at_base(angles, noisy, (0.0, 3.0), sensor.increment_rad,
                                           (0.0, 0.0, 0.0), sensor, 0.2, setting)
        assert noise == (pytest.approx(0.04, rel=0.3) if setting < 0.0 else setting)
        near = wall < 1.5  # 11 beams or more within the smoothing's reach across the beams
        errors[setting] = np.median(np.abs(ranges[near] - wall[near]))
    assert errors[0.0] == np.median(np.abs(noisy - wall)[wall < 1.5])
    # A median of 11 beams or more takes 40 % or more of the noise off, on a wall seen at up to
    # 48 degrees (where the ranges along the beams run apart, the median keeps more of it).
    assert errors[-1.0] < 0.6 * errors[0.0] and errors[0.04] < 0.6 * errors[0.0]
