"""
The optimiser's sensed map, built from each scan at the pose of its stamp.

Odometry in the ``odom_frame`` (or with no frame) fills a :class:`PoseBuffer`; a scan goes into
the map from the pose of its stamp composed with its sensor's mount on the base (TF's, else the
``laser_*`` parameters), once odometry at or after that stamp came (:class:`ScanQueue`). A scan
without a pose is left out of the map, counted and logged.
"""

from __future__ import annotations

import math
from typing import Callable

from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import LaserScan

from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.pose_buffer import PoseBuffer, PoseLookup
from ehpf_ros.nodes.scan_queue import ScanQueue
from ehpf_ros.nodes.transforms import SensorMount
from ehpf_ros.world.frames import compose, sensor_of_scan
from ehpf_ros.world.model import Sensor
from ehpf_ros.world.scan import LoneReturns, usable_ranges

SCANS_WAITING = 50  # scans kept while no odometry at or after their stamp has arrived
WARN_EVERY_S = 5.0  # [s] throttle of repeated warnings


class ScanMapper:
    """Odometry and scans into the sensed map; calls ``on_integrated`` after each scan added."""

    def __init__(self, node, sensed_map: SensedMap, odom_frame: str,
                 mount: tuple[float, float, float], max_extrapolation_s: float,
                 world_sensor: Sensor, robot_radius_m: float,
                 on_integrated: Callable[[], None], scan_noise_std_m: float = -1.0):
        self.sensed_map = sensed_map
        self.odom_frame = odom_frame
        self.world_sensor = world_sensor  # the world file's: its range caps a scan's range_max
        self.robot_radius_m = robot_radius_m
        self.gap_m = 2.0 * robot_radius_m  # [m] invalid returns between returns this close fill
        self.on_integrated = on_integrated
        # [m] the scans' range noise (usable_ranges); negative: read from each scan
        self.scan_noise_std_m = scan_noise_std_m
        self.lone = LoneReturns()  # spurious returns, left out as the planner leaves them out
        self.poses = PoseBuffer(max_extrapolation_s)
        self.queue = ScanQueue(self.poses, SCANS_WAITING)
        self.mount = SensorMount(node, mount)
        self.base_frame = ''  # the odometry's child frame, once odometry came
        self.scans_integrated = 0  # by this node instance
        self.scans_left_out = 0  # arrived, but without a pose for their stamp
        self._logger = node.get_logger()

    def add_odometry(self, msg: Odometry):
        """Keep an odometry's pose; add the scans that waited for it to the map."""
        frame, child = conversions.odometry_frames(msg)
        if frame not in ('', self.odom_frame):
            self._logger.error(f"ignoring odometry in frame '{frame}': expected "
                               f"'{self.odom_frame}' (odom_frame)",
                               throttle_duration_sec=WARN_EVERY_S)
            return
        placed = self.queue.add_pose(conversions.seconds_from_stamp(msg.header.stamp),
                                     conversions.pose_from_odometry(msg))
        if placed is None:
            return
        self.base_frame = child or self.base_frame
        for scan, lookup in placed:
            self._integrate_at_stamp(scan, lookup)

    def add_scan(self, msg: LaserScan):
        """Add a scan to the map, or keep it until odometry of its stamp comes."""
        for scan, lookup in self.queue.add_scan(msg,
                                                conversions.seconds_from_stamp(msg.header.stamp)):
            self._integrate_at_stamp(scan, lookup)

    def _integrate_at_stamp(self, msg: LaserScan, lookup: PoseLookup):
        """Integrate a scan from the pose of its stamp, or leave it out of the map, saying why."""
        if lookup.found:
            self._integrate(msg, lookup.pose)
        else:
            self.scans_left_out += 1
            self._logger.warning(f'{lookup.reason}: leaving the scan out of the map '
                                 f'({self.scans_left_out} left out so far)',
                                 throttle_duration_sec=WARN_EVERY_S)

    def _integrate(self, msg: LaserScan, pose: np.ndarray):
        """Add one scan taken with the base at pose (x, y, yaw) to the map."""
        angles = conversions.scan_angles(msg)
        if len(angles) != len(msg.ranges) or not len(angles):
            self.scans_left_out += 1
            self._logger.warning(f'a scan of {len(msg.ranges)} ranges declares {len(angles)} '
                                 f'angles: leaving it out of the map ({self.scans_left_out} '
                                 'left out so far)', throttle_duration_sec=WARN_EVERY_S)
            return
        sensor = compose(pose, self.mount.of(self.base_frame, conversions.frame_of(msg)))
        # Mapped only as far as its beams sweep densely, as the planner plans it.
        shown = sensor_of_scan(self.world_sensor, msg.angle_increment, len(angles), math.inf)
        ranges, range_max, noise = usable_ranges(angles, conversions.ranges_from_scan(msg),
                                                 conversions.scan_range_limits(msg),
                                                 shown.swept_range_m(self.robot_radius_m),
                                                 self.gap_m, self.scan_noise_std_m)
        stamp = conversions.seconds_from_stamp(msg.header.stamp)
        ranges = self.lone.confirmed(stamp, sensor[:2], sensor[2] + angles, ranges, noise,
                                     self.sensed_map.distance_at)
        self.sensed_map.add_scan(sensor[:2], sensor[2] + angles, ranges, range_max, stamp,
                                 noise)
        self.scans_integrated += 1
        self.on_integrated()
