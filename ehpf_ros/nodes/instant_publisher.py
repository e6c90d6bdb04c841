"""What the simulator publishes at an instant (clock, odometries, TF, collisions, scan), walls."""

from __future__ import annotations

from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32
from visualization_msgs.msg import MarkerArray

from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.qos import LATCHED, SENSOR_SOURCE
from ehpf_ros.world.frames import compose, IDENTITY, inverse

ESTIMATE_TOPIC = 'estimated/odom'  # the odometry seen from map_frame


class InstantPublisher:
    """The simulator's topics and TF, in the frames of its parameters, all in simulated time."""

    def __init__(self, node, map_frame: str, odom_frame: str, base_frame: str, scan_frame: str):
        self.node = node
        self.map_frame, self.odom_frame = map_frame, odom_frame
        self.base_frame, self.scan_frame = base_frame, scan_frame
        # Reliable, as lockstep wants every scan to reach the planner, and as a reliable
        # link carries Gazebo's lockstep with a flight controller. Sending a scan again after
        # a wait instead would break lockstep: a Twist does not say which scan it answers, so
        # a late answer to the first copy would release the next scan, and the planner stops
        # the robot on a copy (not newer than the scan before).
        self.scan_pub = node.create_publisher(LaserScan, 'scan', SENSOR_SOURCE)
        self.odom_pub = node.create_publisher(Odometry, 'odom', 10)
        self.truth_pub = node.create_publisher(Odometry, 'ground_truth/odom', 10)
        self.estimate_pub = node.create_publisher(Odometry, ESTIMATE_TOPIC, 10)
        self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        self.walls_pub = node.create_publisher(MarkerArray, 'walls', LATCHED)
        self.collisions_pub = node.create_publisher(UInt32, 'collisions', LATCHED)
        self.struck_pub = node.create_publisher(UInt32, 'struck', LATCHED)
        self.changing_pub = node.create_publisher(MarkerArray, 'changing', 10)
        self.tf_broadcaster = None  # made by make_tf_broadcasters

    def make_tf_broadcasters(self):
        """Make the TF broadcaster and send the static base -> scan; log why not without tf2."""
        try:
            from tf2_ros import StaticTransformBroadcaster, TransformBroadcaster
        except ImportError:
            self.node.get_logger().info(
                f'tf2_ros cannot be imported here: not broadcasting {self.map_frame} -> '
                f'{self.odom_frame} -> {self.base_frame} -> {self.scan_frame} (odom and '
                'ground_truth/odom carry the poses, the scans are taken at the base)')
            return
        self._static_broadcaster = StaticTransformBroadcaster(self.node)
        self._static_broadcaster.sendTransform(conversions.transform_message(
            IDENTITY, 0.0, self.base_frame, self.scan_frame))
        self.tf_broadcaster = TransformBroadcaster(self.node)

    def publish_walls(self, segments, widths_m):
        """Publish the walls (centre lines and their widths) as markers in the map frame."""
        self.walls_pub.publish(conversions.wall_markers(segments, widths_m, 0.0,
                                                        self.map_frame))

    def publish_changing(self, stamp_s: float, segments: np.ndarray, half_widths_m):
        """Publish what stands of a changing world now (capsules) as markers in the map frame."""
        self.changing_pub.publish(conversions.changing_markers(
            segments, 2.0 * np.asarray(half_widths_m), stamp_s, self.map_frame))

    def publish_odometry(self, stamp_s: float, pose: np.ndarray, estimate: np.ndarray,
                         velocity, map_from_odom: np.ndarray):
        """Publish /clock, odom, the ground truth, the estimate and TF of one instant."""
        odom_pose = compose(inverse(map_from_odom), estimate)
        self.clock_pub.publish(conversions.clock_message(stamp_s))
        self.odom_pub.publish(conversions.odometry_message(
            odom_pose, velocity, stamp_s, self.odom_frame, self.base_frame))
        self.truth_pub.publish(conversions.odometry_message(
            pose, velocity, stamp_s, self.map_frame, self.base_frame))
        self.estimate_pub.publish(conversions.odometry_message(
            estimate, velocity, stamp_s, self.map_frame, self.base_frame))
        if self.tf_broadcaster is not None:
            self.tf_broadcaster.sendTransform([
                conversions.transform_message(map_from_odom, stamp_s, self.map_frame,
                                              self.odom_frame),
                conversions.transform_message(odom_pose, stamp_s, self.odom_frame,
                                              self.base_frame)])
