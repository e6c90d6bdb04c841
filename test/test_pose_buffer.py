"""Tests of pose_buffer.py: the pose at a scan's instant from odometry of other instants."""

import math

import numpy as np
import pytest

from ehpf_ros.nodes.pose_buffer import interpolate_pose, LookupFailure, PoseBuffer


def unicycle(t, speed=0.5, turn=0.4):
    """Return the exact pose at time t [s] of a unicycle on a circle from the origin."""
    yaw = turn * t
    radius = speed / turn
    return np.array([radius * math.sin(yaw), radius * (1.0 - math.cos(yaw)),
                     math.atan2(math.sin(yaw), math.cos(yaw))])


def test_an_empty_buffer_says_so():
    """No pose yet: no answer, and the reason names the stamp."""
    lookup = PoseBuffer().lookup(3.25)
    assert not lookup.found and lookup.failure is LookupFailure.EMPTY
    assert '3.250 s' in lookup.reason and 'no odometry yet' in lookup.reason


def test_exact_and_interpolated_poses():
    """At a kept stamp the pose itself; between two, the straight blend of both."""
    buffer = PoseBuffer()
    buffer.add(1.0, (0.0, 0.0, 0.0))
    buffer.add(2.0, (1.0, 2.0, 0.5))
    assert buffer.lookup(2.0).pose == pytest.approx([1.0, 2.0, 0.5])
    middle = buffer.lookup(1.25)
    assert middle.found and middle.beyond_s == 0.0
    assert middle.pose == pytest.approx([0.25, 0.5, 0.125])


def test_yaw_is_interpolated_the_short_way_round():
    """From 170 to -170 degrees the heading passes 180, not 0."""
    a = np.array([0.0, 0.0, math.radians(170.0)])
    b = np.array([0.0, 0.0, math.radians(-170.0)])
    assert abs(abs(interpolate_pose(a, b, 0.5)[2]) - math.pi) < 1e-12
    assert interpolate_pose(a, b, 0.25)[2] == pytest.approx(math.radians(175.0))


def test_poses_may_come_out_of_order_and_a_repeated_stamp_replaces():
    """Insertion keeps stamp order; the same stamp twice keeps the later pose."""
    buffer = PoseBuffer()
    for stamp in (3.0, 1.0, 2.0):
        buffer.add(stamp, (stamp, 0.0, 0.0))
    buffer.add(2.0, (20.0, 0.0, 0.0))
    assert len(buffer) == 3 and (buffer.oldest_s, buffer.newest_s) == (1.0, 3.0)
    assert buffer.lookup(2.0).pose[0] == 20.0
    assert buffer.lookup(1.5).pose[0] == pytest.approx(10.5)


def test_extrapolation_is_bounded_on_both_sides():
    """Beyond the poses kept: the motion of the last two, at most max_extrapolation_s."""
    buffer = PoseBuffer(max_extrapolation_s=0.1)
    buffer.add(1.0, (0.0, 0.0, 0.0))
    buffer.add(1.02, (0.01, 0.0, 0.02))  # 0.5 m/s, 1 rad/s
    ahead = buffer.lookup(1.1)
    assert ahead.found and ahead.beyond_s == pytest.approx(0.08)
    assert ahead.pose == pytest.approx([0.05, 0.0, 0.1])
    too_far = buffer.lookup(1.2)
    assert not too_far.found and too_far.failure is LookupFailure.TOO_FAR_AHEAD
    assert '0.180 s older' in too_far.reason
    before = buffer.lookup(0.95)
    assert before.found and before.pose == pytest.approx([-0.025, 0.0, -0.05])
    too_old = buffer.lookup(0.8)
    assert too_old.failure is LookupFailure.TOO_OLD and '0.200 s older than' in too_old.reason
    single = PoseBuffer(max_extrapolation_s=0.1)
    single.add(5.0, (1.0, 1.0, 1.0))
    assert single.lookup(5.05).pose == pytest.approx([1.0, 1.0, 1.0])  # held, no motion known


def test_old_poses_go_and_bad_ones_are_refused():
    """Only keep_s seconds of poses are kept; non-finite poses and stamps are not taken."""
    buffer = PoseBuffer(keep_s=1.0)
    for k in range(300):
        buffer.add(k * 0.02, (k, 0.0, 0.0))
    assert buffer.newest_s == pytest.approx(5.98)
    assert buffer.oldest_s >= buffer.newest_s - 1.0 - 1e-9 and len(buffer) == 51
    assert not buffer.add(7.0, (math.nan, 0.0, 0.0))
    assert not buffer.add(math.inf, (0.0, 0.0, 0.0))
    assert buffer.newest_s == pytest.approx(5.98)


def test_time_going_back_starts_the_buffer_again():
    """A restarted simulation stamps from 0 again: its poses are taken, the old ones go."""
    buffer = PoseBuffer(keep_s=1.0)
    for k in range(100):
        buffer.add(40.0 + 0.1 * k, (1.0, 0.0, 0.0))
    buffer.add(0.0, (5.0, 5.0, 0.0))
    buffer.add(0.1, (5.0, 5.0, 0.0))
    assert len(buffer) == 2 and buffer.newest_s == pytest.approx(0.1)
    assert buffer.lookup(0.05).pose == pytest.approx([5.0, 5.0, 0.0])
    buffer.add(-0.5, (0.0, 0.0, 0.0))  # late, but within keep_s: kept beside the others
    assert len(buffer) == 3


def test_fifty_hertz_odometry_gives_the_pose_of_ten_hertz_scans_to_a_millimetre():
    """A turning robot: interpolated poses are far closer than the nearest odometry's."""
    buffer = PoseBuffer(keep_s=20.0)
    for k in range(500):  # 10 s of 50 Hz odometry
        buffer.add(k * 0.02, unicycle(k * 0.02))
    errors, nearest_errors = [], []
    for stamp in np.arange(0.007, 9.9, 0.1):  # scans between the odometry stamps
        truth = unicycle(stamp)
        lookup = buffer.lookup(stamp)
        errors.append(np.hypot(*(lookup.pose[:2] - truth[:2])))
        nearest = unicycle(round(stamp / 0.02) * 0.02)
        nearest_errors.append(np.hypot(*(nearest[:2] - truth[:2])))
    assert max(errors) < 1e-3  # [m]; a chord of a 1.25 m circle, 1 cm long
    assert max(nearest_errors) > 3.0 * max(errors)
