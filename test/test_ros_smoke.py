"""The real rclpy works here: a LaserScan published on a private context arrives."""

import math

import pytest
import rclpy  # a missing rclpy must fail this module, not skip it
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

pytestmark = pytest.mark.ros


def test_laserscan_round_trip(ros_context, ros_namespace, spin_until):
    """A scan published by one node reaches a subscriber of another through a real executor."""
    talker = Node('smoke_talker', namespace=ros_namespace, context=ros_context)
    listener = Node('smoke_listener', namespace=ros_namespace, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(talker)
    executor.add_node(listener)
    received = []
    listener.create_subscription(LaserScan, 'scan', received.append, qos_profile_sensor_data)
    publisher = talker.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)

    scan = LaserScan()
    scan.header.frame_id = 'base_scan'
    scan.angle_min, scan.angle_max = -math.pi, math.pi
    scan.angle_increment = 2 * math.pi / 4
    scan.range_min, scan.range_max = 0.05, 1.5
    scan.ranges = [1.0, math.inf, 0.5, math.nan]
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0)
        assert spin_until(executor, lambda: (publisher.publish(scan), bool(received))[1], 10.0)
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()

    got = received[0]
    assert got.header.frame_id == 'base_scan'
    assert got.ranges[0] == pytest.approx(1.0)
    assert math.isinf(got.ranges[1]) and math.isnan(got.ranges[3])
    assert rclpy.ok(context=ros_context)
