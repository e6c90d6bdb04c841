"""Tests of ehpf_ros.nodes.conversions: every field written is read back, REP 103 / 117 kept."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from visualization_msgs.msg import Marker

from ehpf_ros.nodes import conversions as conv
from ehpf_ros.planning.status import PlannerState, PlannerStatus


@pytest.mark.parametrize('seconds, sec, nanosec', [
    (0.0, 0, 0), (41.2, 41, 200_000_000), (1.999_999_999_6, 2, 0), (0.1 * 3, 0, 300_000_000)])
def test_stamps_round_to_the_nanosecond_and_read_back(seconds, sec, nanosec):
    """A time in seconds becomes sec + nanosec (carrying into sec) and reads back."""
    stamp = conv.stamp_from_seconds(seconds)
    assert (stamp.sec, stamp.nanosec) == (sec, nanosec)
    assert conv.seconds_from_stamp(stamp) == pytest.approx(seconds, abs=1e-9)
    assert conv.clock_message(seconds).clock == stamp


@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.9, math.pi - 1e-9])
def test_yaw_survives_the_quaternion(yaw):
    """A rotation about z is a unit quaternion that gives the yaw back."""
    q = conv.quaternion_from_yaw(yaw)
    assert q.x == 0.0 and q.y == 0.0
    assert math.hypot(q.z, q.w) == pytest.approx(1.0)
    assert conv.yaw_from_quaternion(q) == pytest.approx(yaw)


def test_laser_scan_keeps_inf_nan_and_the_angles():
    """Ranges pass as float32 with inf and NaN; angle_max is the last beam's angle."""
    ranges = np.array([1.0, np.inf, 0.5, np.nan])
    msg = conv.laser_scan_message(ranges, 2.5, 'base_scan', -math.pi, math.pi / 2, 0.02, 1.5,
                                  scan_time=0.1)
    assert msg.header.frame_id == 'base_scan'
    assert conv.seconds_from_stamp(msg.header.stamp) == pytest.approx(2.5)
    assert msg.angle_max == pytest.approx(math.pi / 2)
    assert (msg.range_min, msg.range_max, msg.time_increment) == pytest.approx((0.02, 1.5, 0.0))
    assert msg.scan_time == pytest.approx(0.1)
    back = conv.ranges_from_scan(msg)
    assert back[0] == 1.0 and back[2] == 0.5
    assert np.isposinf(back[1]) and np.isnan(back[3])
    np.testing.assert_allclose(conv.scan_angles(msg), [-math.pi, -math.pi / 2, 0, math.pi / 2],
                               atol=1e-6)


def test_odometry_round_trip():
    """Pose, body velocity, frames and stamp of an Odometry read back."""
    msg = conv.odometry_message(np.array([1.5, -2.0, 0.4]), np.array([0.3, 0.05, -0.2]), 7.01)
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    assert conv.seconds_from_stamp(msg.header.stamp) == pytest.approx(7.01)
    np.testing.assert_allclose(conv.pose_from_odometry(msg), [1.5, -2.0, 0.4])
    np.testing.assert_allclose(conv.velocity_from_odometry(msg), [0.3, 0.05, -0.2])


def test_transform_of_a_pose():
    """The odom -> base_link transform carries the pose."""
    msg = conv.transform_message(np.array([1.0, 2.0, -0.5]), 3.0)
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    assert (msg.transform.translation.x, msg.transform.translation.y) == (1.0, 2.0)
    assert conv.yaw_from_quaternion(msg.transform.rotation) == pytest.approx(-0.5)


def test_twist_round_trip_and_finiteness():
    """A twist of (vx, w, vy) reads back as (vx, vy, w); any NaN or inf field makes it unfit."""
    msg = conv.twist_message(0.4, -0.3, vy=0.1)
    assert conv.velocity_from_twist(msg) == pytest.approx((0.4, 0.1, -0.3))
    assert conv.twist_is_finite(msg)
    for field, value in (('x', math.nan), ('z', math.inf)):
        bad = Twist()
        setattr(bad.linear if field == 'x' else bad.angular, field, value)
        assert not conv.twist_is_finite(bad)


def test_wall_markers_draw_every_segment():
    """One LINE_LIST marker, two points a wall, its width the wall thickness; reads back."""
    segments = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 1.0, 2.0], [3.0, 3.0, 4.0, 5.0]])
    msg = conv.wall_markers(segments, 0.1, 0.0)
    assert len(msg.markers) == 1
    marker = msg.markers[0]
    assert marker.type == Marker.LINE_LIST and marker.header.frame_id == 'odom'
    assert marker.scale.x == pytest.approx(0.1) and len(marker.points) == 6
    assert marker.color.a == 1.0 and marker.pose.orientation.w == 1.0
    np.testing.assert_array_equal(conv.segments_from_markers(msg), segments)


def test_wall_markers_group_walls_by_width_and_draw_posts_as_spheres():
    """Walls of two widths: a LINE_LIST each; a post: a SPHERE_LIST of its diameter."""
    segments = np.array([[0.0, 0.0, 1.0, 0.0], [2.0, 2.0, 2.0, 2.0], [1.0, 0.0, 1.0, 2.0]])
    msg = conv.wall_markers(segments, np.array([0.1, 0.3, 0.05]), 0.0)
    kinds = [(m.type, round(m.scale.x, 3), len(m.points)) for m in msg.markers]
    assert kinds == [(Marker.LINE_LIST, 0.05, 2), (Marker.LINE_LIST, 0.1, 2),
                     (Marker.SPHERE_LIST, 0.3, 1)]
    assert [m.id for m in msg.markers] == [0, 1, 2]
    np.testing.assert_array_equal(conv.segments_from_markers(msg), segments[[2, 0]])


def test_count_message():
    """A count becomes a UInt32."""
    assert conv.count_message(3).data == 3


def test_path_round_trip_and_headings():
    """A Path keeps its points and each pose faces the next point."""
    points = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    msg = conv.path_message(points, 2.5)
    assert msg.header.frame_id == 'odom'
    assert conv.seconds_from_stamp(msg.header.stamp) == pytest.approx(2.5)
    np.testing.assert_allclose(conv.points_from_path(msg), points)
    yaws = [conv.yaw_from_quaternion(p.pose.orientation) for p in msg.poses]
    assert yaws == pytest.approx([0.0, math.pi / 2, math.pi / 2])


def test_empty_path_and_pose_array():
    """Empty inputs give empty messages and back (N, 2) arrays with N = 0."""
    assert conv.points_from_path(conv.path_message(np.zeros((0, 2)), 0)).shape \
        == (0, 2)
    assert conv.points_from_pose_array(
        conv.pose_array_message(np.zeros((0, 2)), 0)).shape == (0, 2)


def test_pose_array_round_trip():
    """Projected points survive a PoseArray."""
    points = np.array([[8.1, 6.4], [7.0, 5.5]])
    np.testing.assert_allclose(
        conv.points_from_pose_array(conv.pose_array_message(points, 1.0)), points)


def test_field_grid_scales_potential_and_marks_unknown():
    """V in [0, 1] becomes 0..100, NaN becomes -1, row-major from the origin."""
    potential = np.array([[np.nan, 0.5, 1.0], [0.0, 0.254, 0.256]])
    msg = conv.field_grid_message(potential, 0.05, (1.0, 2.0), 3.0)
    assert (msg.info.height, msg.info.width) == (2, 3)
    assert list(msg.data) == [-1, 50, 100, 0, 25, 26]
    assert msg.info.origin.position.x == 1.0 and msg.info.resolution == pytest.approx(0.05)
    back = conv.potential_from_field_grid(msg)
    assert np.isnan(back[0, 0]) and back[0, 2] == 1.0


def test_status_round_trip():
    """The planner status survives its DiagnosticArray, with a level that matches the state."""
    status = PlannerStatus(PlannerState.UNREACHABLE, attempt=2, stamp_s=41.2,
                           message='no frontier left', distance_to_goal_m=3.5,
                           local_fields=9, path_length_m=13.9, attempts=3,
                           abandoned_at=((1.5, 2.25),), waited_at=((0.1, 0.2), (3.0, 4.0)),
                           replanned_at=((5.5, -0.5),))
    msg = conv.status_message(status)
    assert msg.status[0].level == bytes([2])
    assert conv.status_from_message(msg) == status


def test_foreign_diagnostics_are_not_a_status():
    """A DiagnosticArray from another node is not mistaken for the planner's status."""
    msg = conv.status_message(PlannerStatus(PlannerState.DRIVING, 1, 0.0, 'driving'))
    msg.status[0].name = 'some other node'
    assert conv.status_from_message(msg) is None


@pytest.mark.parametrize('yaw', [math.inf, -math.inf, math.nan])
def test_an_odometry_of_no_finite_yaw_is_built_with_a_nan_orientation(yaw):
    """A pose of infinite or NaN yaw makes a message (NaN quaternion), not a ValueError."""
    msg = conv.odometry_message((1.0, 2.0, yaw), (0.0, 0.0, 0.0), 0.5)
    q = msg.pose.pose.orientation
    assert math.isnan(q.z) and math.isnan(q.w)
    assert not np.isfinite(conv.pose_from_odometry(msg)[2])


@pytest.mark.parametrize('increment, beams', [
    (2 * math.pi / 100_000, 100_000),  # 100 000 beams over the circle: declared
    (-0.01, 100),  # a clockwise scan: declared
    (1e-20, None),  # 1000 beams within 1e-17 rad: no sensor, no region with an area
    (0.0, None),
    (math.nan, None),
])
def test_a_scan_declares_beams_only_at_an_increment_a_sensor_can_have(increment, beams):
    """Beams 1e-20 rad apart declare none (the planner refuses the scan); real sensors do."""
    count = 1000 if beams is None else beams
    msg = conv.laser_scan_message(np.ones(count), 0.0, 'laser', 0.0, increment, 0.02, 1.5)
    assert conv.declared_beam_count(msg) == beams
    assert len(conv.scan_angles(msg)) == (beams or 0)
