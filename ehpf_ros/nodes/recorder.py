"""
The experiment's ``recorder`` node: hears simulator and planner, keeps what the report needs.

Subscribes ``ground_truth/odom`` (every message: the simulator's true pose in the world file's
frame, which a reset puts back at the start while ``odom`` goes on), ``collisions``, ``struck``
(in a changing world), ``ehpf/status``, ``ehpf/projected_points``, ``ehpf/local_path``,
``ehpf/evolved_path``, and, during attempt 1 only, ``scan`` (the sensed regions) and
``ehpf/local_field`` (the example field of the report). It publishes nothing and never answers
a scan, so it cannot change the run. Messages are converted and appended to a
:class:`ehpf_ros.evaluation.recording.Recording`; turning that into results is ROS-free
(recording.py).
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32

from ehpf_ros.evaluation.recording import LocalField, Recording, Scan
from ehpf_ros.nodes import conversions

# Deep and reliable: in lockstep nothing is lost at the source, and rclpy takes one message per
# topic per executor wait, so a burst must wait in the queue rather than be dropped.
DEEP_RELIABLE = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
DEEP_SENSOR = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                         reliability=qos_profile_sensor_data.reliability,
                         durability=qos_profile_sensor_data.durability)
LATCHED_ROUTE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Recorder(Node):
    """The recorder node; keyword arguments (context, namespace, overrides) go to Node."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self.recording = Recording()
        self.last_odom_s = float('-inf')  # [s] stamp of the newest odometry heard
        self.first_end_s: float | None = None  # [s] stamp of the status ending attempt 1
        self.create_subscription(Odometry, 'ground_truth/odom', self._on_odom, DEEP_RELIABLE)
        self.create_subscription(UInt32, 'collisions', self._on_collisions, DEEP_RELIABLE)
        self.create_subscription(UInt32, 'struck', self._on_struck, DEEP_RELIABLE)
        self.create_subscription(DiagnosticArray, 'ehpf/status', self._on_status, DEEP_RELIABLE)
        self.create_subscription(PoseArray, 'ehpf/projected_points', self._on_projected,
                                 DEEP_RELIABLE)
        self.create_subscription(Path, 'ehpf/local_path', self._on_local_path, DEEP_RELIABLE)
        self.create_subscription(Path, 'ehpf/evolved_path', self._on_evolved_path,
                                 LATCHED_ROUTE)
        self.create_subscription(LaserScan, 'scan', self._on_scan, DEEP_SENSOR)
        self.create_subscription(OccupancyGrid, 'ehpf/local_field', self._on_local_field,
                                 DEEP_RELIABLE)

    def _first_attempt_running(self, stamp_s: float) -> bool:
        return self.first_end_s is None or stamp_s <= self.first_end_s

    def _on_odom(self, msg: Odometry):
        stamp = conversions.seconds_from_stamp(msg.header.stamp)
        x, y, yaw = conversions.pose_from_odometry(msg).tolist()
        self.recording.odom.append((stamp, x, y, yaw))
        self.last_odom_s = max(self.last_odom_s, stamp)

    def _on_collisions(self, msg: UInt32):
        self.recording.collisions.append(conversions.count_from_message(msg))

    def _on_struck(self, msg: UInt32):
        self.recording.struck.append(conversions.count_from_message(msg))

    def _on_status(self, msg: DiagnosticArray):
        status = conversions.status_from_message(msg)
        if status is None:
            return
        self.recording.statuses.append((status, time.monotonic()))
        if self.first_end_s is None and status.attempt == 1 and status.state.ends_attempt:
            self.first_end_s = status.stamp_s

    def _on_projected(self, msg: PoseArray):
        self.recording.projected_points.append((
            conversions.seconds_from_stamp(msg.header.stamp),
            conversions.points_from_pose_array(msg)))

    def _on_local_path(self, msg: Path):
        self.recording.local_paths.append((conversions.seconds_from_stamp(msg.header.stamp),
                                           conversions.points_from_path(msg)))

    def _on_evolved_path(self, msg: Path):
        self.recording.evolved_paths.append((conversions.seconds_from_stamp(msg.header.stamp),
                                             conversions.points_from_path(msg)))

    def _on_scan(self, msg: LaserScan):
        stamp = conversions.seconds_from_stamp(msg.header.stamp)
        angles = conversions.scan_angles(msg)
        if self._first_attempt_running(stamp) and len(angles) == len(msg.ranges):
            self.recording.scans.append(Scan(stamp, angles, conversions.ranges_from_scan(msg),
                                             float(msg.range_max)))

    def _on_local_field(self, msg: OccupancyGrid):
        stamp = conversions.seconds_from_stamp(msg.header.stamp)
        if self._first_attempt_running(stamp):
            resolution, origin = conversions.field_grid_geometry(msg)
            self.recording.local_fields.append(LocalField(
                stamp, conversions.potential_from_field_grid(msg), resolution, origin))
