"""
The ``optimiser`` node: remembers every attempt and evolves the route for the next one.

Subscribes ``odom`` and ``scan`` (both best effort), ``ehpf/projected_points`` (PoseArray),
``ehpf/path`` (Path) and ``ehpf/status`` (DiagnosticArray); publishes ``ehpf/evolved_path``
(Path, transient local, depth 1). From the world file it takes only what the robot knows before
it moves: start, goal, bounds and its own radius, never the walls. On a status that ends attempt
k (once per k) it waits for the path and projected points of that instant (stamp >= the status
stamp, at most ``attempt_data_timeout_s`` wall seconds), records the attempt, evolves a route
(:func:`ehpf_ros.learning.evolution.evolve_route`), publishes it stamped with the status stamp and
saves the memory file atomically. The memory (attempts, the attempt in progress, the map, the last
route) is also saved every ``save_every_scans`` integrated scans and when the node is destroyed.
On start-up the node loads it and republishes the last route at once for a late planner, if it
still passes the safety check on the remembered map, stamped with the attempt end it answers
(the planner takes a route only for the attempt end of the same stamp).

A stop that saves nothing (kill -9, a power cut) loses what came after the last save, and no
more: fewer than ``save_every_scans`` integrated scans of the map (with the scans still queued
or waiting for odometry), the path and projected points of the attempt in progress received
since (the planner sends both whole with every status, so a planner that runs on makes them
good), and an attempt end that was still waiting for them (at most ``attempt_data_timeout_s``).
An attempt, once recorded, is saved before its route is evolved, marked so in the status text;
a node started from that file evolves the route again (the same route: same memory and seed).

Each scan that arrives goes into the sensed map from the pose of its stamp (interpolated between
the odometry around it) and its sensor's mount on the base. One newer than the odometry waits
for odometry at or after its stamp; when more than ``SCANS_WAITING`` wait, the oldest is placed
with a pose extrapolated by at most ``max_pose_extrapolation_s`` or, failing that, left out
(counted in ``scans_left_out`` and logged). A scan lost on the way never arrives: the
subscription is best effort, as REP 2003 has sensor subscribers take it, so that a best-effort
driver is heard too (a reliable subscription would match none). A map of many overlapping scans
needs no particular one: what only a lost scan saw stays unknown until another scan sees it.

The memory's status text is :mod:`ehpf_ros.nodes.memory_keeper`'s.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path as FilePath

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from ehpf_ros.learning.evolution import Attempt, evolve_route, EvolvedRoute, NoSafeRouteError
from ehpf_ros.learning.routes import Mode, route_is_safe
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.memory_keeper import (MemoryKeeper, NANOSECONDS_PER_SECOND,
                                          parse_status_record, status_record)
from ehpf_ros.nodes.optimiser_parameters import default_memory_file, evolution_settings, SETTINGS
from ehpf_ros.nodes.parameters import declare_settings
from ehpf_ros.nodes.pose_buffer import PoseBuffer
from ehpf_ros.nodes.qos import LATCHED, sensor_stream
from ehpf_ros.nodes.runner import run
from ehpf_ros.nodes.transforms import SensorMount
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.world.frames import compose
from ehpf_ros.world.model import load_world, path_length
from ehpf_ros.world.scan import clean_ranges, fill_invalid_returns

# Scans (and odoms) queued per subscription while a route is evolved: 5 s at 10 Hz; beyond
# that the oldest are dropped.
SCAN_QUEUE_DEPTH = 50
SCANS_WAITING = 50  # scans kept while no odometry at or after their stamp has arrived
WARN_EVERY_S = 5.0  # [s] throttle of repeated warnings
# Best effort (the module docstring says why), with a deeper queue than a sensor's.
SENSOR_STREAM = sensor_stream(SCAN_QUEUE_DEPTH)
RESUME_DELAY_S = 1e-3  # [s] wall time from start-up to evolving a route a stop interrupted


class Optimiser(Node):
    """The optimiser node; keyword arguments (context, namespace, overrides) go to Node."""

    def __init__(self, **kwargs):
        super().__init__('optimiser', **kwargs)
        value = declare_settings(self, SETTINGS)
        try:
            self.mode = Mode.parse(value['mode'])
        except ValueError as error:
            raise ValueError(f'parameter mode: {error}') from None
        self.world = load_world(value['world'])
        self.seed = value['seed']
        self.save_every_scans = value['save_every_scans']
        self.attempt_data_timeout_s = value['attempt_data_timeout_s']
        self.check_margin_m = value['check_margin_m']
        self.settings = evolution_settings(value)
        self.start_xy = np.asarray(self.world.start[:2], dtype=float)
        self.goal_xy = np.asarray(self.world.goal, dtype=float)
        self.robot_radius_m = self.world.robot_radius_m
        self.memory_path = (FilePath(os.path.expanduser(value['memory_file']))
                            if value['memory_file']
                            else default_memory_file(self.world.name, self.mode))
        self.keeper = MemoryKeeper(self.memory_path, self.world.name, self.mode,
                                   SensedMap.for_world(self.world, value['map_resolution_m']))
        for loaded in self.keeper.loads:
            if loaded.moved_to is not None:
                self.get_logger().error(loaded.message)
            else:
                self.get_logger().info(loaded.message)
        self.memory = self.keeper.memory
        self.memory_load = self.keeper.loads[-1]
        record = parse_status_record(self.memory.status)
        # The last attempt end handled: (attempt, stamp [ns]), None before the first.
        self._last_end = None if record is None else (record.attempt, record.stamp_ns)

        self.scans_integrated = 0  # by this node instance
        self.scans_left_out = 0  # arrived, but without a pose for their stamp
        self.routes_published = 0
        self.odom_frame = value['odom_frame']
        self.poses = PoseBuffer(value['max_pose_extrapolation_s'])
        self.mount = SensorMount(self, (value['laser_x_m'], value['laser_y_m'],
                                        value['laser_yaw_rad']))
        self.base_frame = ''  # the odometry's child frame, once odometry came
        self._scans_waiting: list[LaserScan] = []  # in arrival order, for later odometry
        self._path: tuple[int, np.ndarray] | None = None  # latest (stamp [ns], points)
        self._points: tuple[int, np.ndarray] | None = None
        self._pending: tuple[PlannerStatus, int] | None = None  # attempt end being waited on
        self._pending_timer = None
        self._resume_timer = None  # evolves a route that a stop of the node interrupted
        # Steady: the wait it times (the planner's last messages of an attempt in transit) is
        # wall time, whatever clock the robot's stamps come from.
        self._wall_clock = RosClock(clock_type=ClockType.STEADY_TIME)

        self.route_pub = self.create_publisher(Path, 'ehpf/evolved_path', LATCHED)
        self.proven_pub = self.create_publisher(Path, 'ehpf/proven_path', LATCHED)
        # odom first: the odometry of a scan's instant is published just before the scan.
        self.create_subscription(Odometry, 'odom', self._on_odom, SENSOR_STREAM)
        self.create_subscription(LaserScan, 'scan', self._on_scan, SENSOR_STREAM)
        self.create_subscription(PoseArray, 'ehpf/projected_points', self._on_points, 10)
        self.create_subscription(Path, 'ehpf/path', self._on_path, 10)
        self.create_subscription(DiagnosticArray, 'ehpf/status', self._on_status, 10)

        stamp_ns = self._last_end[1] if self._last_end is not None else 0
        self._publish_proven(stamp_ns)
        if record is not None and record.evolving:
            # Stopped while evolving that attempt's route: evolve it again (the same memory
            # and seed give the same route), once spinning, as a constructor must not block.
            # The route in memory is the attempt before's, no answer to this one.
            self._resume_timer = self.create_timer(RESUME_DELAY_S, self._resume_evolution,
                                                   clock=self._wall_clock)
        else:
            self._republish_last_route(stamp_ns)
        self.get_logger().info(
            f"world '{self.world.name}', mode '{self.mode.value}', memory {self.memory_path}, "
            f'{self.settings.population} x {self.settings.generations} GA, seed {self.seed}')

    # --- memory ---------------------------------------------------------------------------

    def save(self) -> bool:
        """Write the memory file atomically now; log an error and return False if it fails."""
        try:
            self.keeper.save()
        except OSError as error:
            self.get_logger().error(f'could not save the memory file {self.memory_path}: '
                                    f'{error}', throttle_duration_sec=WARN_EVERY_S)
            return False
        return True

    def destroy_node(self):
        """Save what has not been saved, then destroy the node."""
        if self.keeper.dirty:
            self.save()
        super().destroy_node()

    # --- the sensed map -------------------------------------------------------------------

    def _on_odom(self, msg: Odometry):
        frame, child = conversions.odometry_frames(msg)
        if frame not in ('', self.odom_frame):
            self.get_logger().error(f"ignoring odometry in frame '{frame}': expected "
                                    f"'{self.odom_frame}' (odom_frame)",
                                    throttle_duration_sec=WARN_EVERY_S)
            return
        if not self.poses.add(conversions.seconds_from_stamp(msg.header.stamp),
                              conversions.pose_from_odometry(msg)):
            return
        self.base_frame = child or self.base_frame
        waiting, self._scans_waiting = self._scans_waiting, []
        for scan in waiting:
            if conversions.seconds_from_stamp(scan.header.stamp) <= self.poses.newest_s:
                self._integrate_at_stamp(scan)
            else:
                self._scans_waiting.append(scan)

    def _on_scan(self, msg: LaserScan):
        if conversions.seconds_from_stamp(msg.header.stamp) <= self.poses.newest_s:
            self._integrate_at_stamp(msg)
            return
        self._scans_waiting.append(msg)
        if len(self._scans_waiting) > SCANS_WAITING:
            self._integrate_at_stamp(self._scans_waiting.pop(0))  # extrapolated, or left out

    def _integrate_at_stamp(self, msg: LaserScan):
        """Integrate a scan from the pose of its stamp, or leave it out of the map, saying why."""
        lookup = self.poses.lookup(conversions.seconds_from_stamp(msg.header.stamp))
        if lookup.found:
            self._integrate(msg, lookup.pose)
        else:
            self.scans_left_out += 1
            self.get_logger().warning(f'{lookup.reason}: leaving the scan out of the map '
                                      f'({self.scans_left_out} left out so far)',
                                      throttle_duration_sec=WARN_EVERY_S)

    def _integrate(self, msg: LaserScan, pose: np.ndarray):
        """Add one scan taken with the base at pose (x, y, yaw) to the map; save every few."""
        sensor = compose(pose, self.mount.of(self.base_frame, conversions.frame_of(msg)))
        angles = conversions.scan_angles(msg)
        range_min, range_max = conversions.scan_range_limits(msg)
        range_max = min(range_max, self.world.sensor.range_m)
        ranges = fill_invalid_returns(angles, clean_ranges(conversions.ranges_from_scan(msg),
                                                           range_min, range_max),
                                      2.0 * self.robot_radius_m)
        self.memory.sensed_map.add_scan(sensor[:2], sensor[2] + angles, ranges, range_max)
        self.scans_integrated += 1
        self.keeper.dirty = True
        if self.scans_integrated % self.save_every_scans == 0:
            self.save()

    # --- the attempt ----------------------------------------------------------------------

    def _after_last_end(self, stamp_ns: int) -> bool:
        return self._last_end is None or stamp_ns > self._last_end[1]

    def _on_path(self, msg: Path):
        stamp_ns = conversions.nanoseconds_from_stamp(msg.header.stamp)
        self._path = (stamp_ns, conversions.points_from_path(msg))
        self._note_current(stamp_ns)

    def _on_points(self, msg: PoseArray):
        stamp_ns = conversions.nanoseconds_from_stamp(msg.header.stamp)
        self._points = (stamp_ns, conversions.points_from_pose_array(msg))
        self._note_current(stamp_ns)

    def _note_current(self, stamp_ns: int):
        """Keep the attempt in progress in the memory; finish a pending attempt end."""
        if self._pending is not None:
            self._finish_if_ready()
        elif self._after_last_end(stamp_ns):
            self.memory.current = self._attempt_so_far(reached_goal=False)
            self.keeper.dirty = True

    def _attempt_so_far(self, reached_goal: bool) -> Attempt:
        """Return the attempt from the latest path and projected points (memory's if none)."""
        current = self.memory.current
        path = (self._path[1] if self._path is not None
                else current.driven_path if current is not None else np.zeros((0, 2)))
        points = (self._points[1] if self._points is not None
                  else current.projected_points if current is not None else np.zeros((0, 2)))
        return Attempt(projected_points=points, driven_path=path, reached_goal=reached_goal)

    def _on_status(self, msg: DiagnosticArray):
        status = conversions.status_from_message(msg)
        if status is None:
            return
        stamp_ns = conversions.nanoseconds_from_stamp(msg.header.stamp)
        if self._last_end is not None and (status.attempt < self._last_end[0]
                                           or stamp_ns < self._last_end[1]):
            self.get_logger().info(
                f'attempt {status.attempt} at {status.stamp_s:.3f} s comes before the last '
                f'attempt end handled (attempt {self._last_end[0]} at '
                f'{self._last_end[1] / NANOSECONDS_PER_SECOND:.3f} s): a new run; its attempts '
                'add to the memory')
            self._last_end = None
            # What came later than this status belongs to the run before.
            if self._path is not None and self._path[0] > stamp_ns:
                self._path = None
            if self._points is not None and self._points[0] > stamp_ns:
                self._points = None
        if not status.state.ends_attempt:
            return
        if self._last_end is not None and status.attempt <= self._last_end[0]:
            return  # this attempt's end was handled already
        if self._pending is not None:
            if self._pending[0].attempt == status.attempt:
                return
            self._finish(timed_out=True)
        self._pending = (status, stamp_ns)
        self._finish_if_ready()
        if self._pending is not None:
            self._pending_timer = self.create_timer(
                max(self.attempt_data_timeout_s, 1e-3), self._on_pending_timeout,
                clock=self._wall_clock)

    def _on_pending_timeout(self):
        if self._pending is not None:
            self._finish(timed_out=True)

    def _finish_if_ready(self):
        _, stamp_ns = self._pending
        if all(latest is not None and latest[0] >= stamp_ns
               for latest in (self._path, self._points)):
            self._finish(timed_out=False)

    def _finish(self, timed_out: bool):
        """Record the pending attempt, evolve the next route, publish it and save."""
        status, stamp_ns = self._pending
        self._pending = None
        if self._pending_timer is not None:
            self._pending_timer.cancel()
            self.destroy_timer(self._pending_timer)
            self._pending_timer = None
        if timed_out:
            self.get_logger().warning(
                f'the path or projected points of attempt {status.attempt} at '
                f'{status.stamp_s:.3f} s did not arrive within {self.attempt_data_timeout_s:g} '
                's: recording the latest ones received')
        attempt = self._attempt_so_far(status.state is PlannerState.GOAL_REACHED)
        self.memory.attempts.append(attempt)
        self.memory.current = None
        self._last_end = (status.attempt, stamp_ns)
        self._path = self._points = None
        # On disk before the route is evolved (the GA takes most of a second): a stop of the
        # node in between loses no attempt, and the mark makes the restarted node evolve that
        # route.
        self.memory.status = status_record(status, stamp_ns, evolving=True)
        self.keeper.dirty = True
        self.save()
        self._publish_proven(stamp_ns)
        self._evolve_and_save(status, stamp_ns)

    def _resume_evolution(self):
        """Evolve, publish and save the route of the attempt end the memory marks unevolved."""
        self._resume_timer.cancel()
        self.destroy_timer(self._resume_timer)
        self._resume_timer = None
        record = parse_status_record(self.memory.status)
        if record is None or not record.evolving:
            return  # a status of a new run came first and was handled
        self.get_logger().warning(
            f'the node stopped while evolving the route after attempt {record.attempt} at '
            f'{record.stamp_ns / NANOSECONDS_PER_SECOND:.3f} s: evolving it again')
        self._evolve_and_save(PlannerStatus(record.state, record.attempt,
                                            record.stamp_ns / NANOSECONDS_PER_SECOND),
                              record.stamp_ns)

    def _evolve_and_save(self, status: PlannerStatus, stamp_ns: int):
        try:
            self._evolve(status, stamp_ns)
        finally:
            self.memory.status = status_record(status, stamp_ns)
            self.keeper.dirty = True
            self.save()

    def _evolve(self, status: PlannerStatus, stamp_ns: int):
        began = time.perf_counter()
        try:
            route = evolve_route(self.memory.attempts, self.memory.sensed_map, self.start_xy,
                                 self.goal_xy, self.robot_radius_m, self.mode,
                                 self.seed + status.attempt, self.settings,
                                 previous=self.memory.last_route)
        except NoSafeRouteError as error:
            self.get_logger().error(f'attempt {status.attempt} ({status.state.value}): {error};'
                                    ' publishing an empty route (the planner takes the known '
                                    'way)')
            self._publish_none(stamp_ns)
            return
        elapsed_ms = (time.perf_counter() - began) * 1e3
        if not route_is_safe(route.via_points, self.memory.sensed_map, self.robot_radius_m,
                             self.mode, self.check_margin_m):
            self.get_logger().error(f'attempt {status.attempt}: the evolved route fails the '
                                    'safety check on the sensed map; publishing an empty route '
                                    '(the planner takes the known way)')
            self._publish_none(stamp_ns)
            return
        self.memory.last_route = route
        self._publish(route, stamp_ns)
        self.get_logger().info(
            f'attempt {status.attempt} ({status.state.value}): evolved a route of '
            f'{route.length_m:.2f} m, {len(route.via_points)} via points, '
            f'{route.crosses_unknown_m:.2f} m unknown, in {elapsed_ms:.0f} ms')

    def _republish_last_route(self, stamp_ns: int):
        """
        Publish the remembered route again, for a planner waiting on the attempt end it answers.

        It keeps the stamp of that attempt end, so a planner of another run or attempt does not
        take it; and it is checked on the remembered map like every route published.
        """
        route = self.memory.last_route
        if route is None:
            return
        if not route_is_safe(route.via_points, self.memory.sensed_map, self.robot_radius_m,
                             self.mode, self.check_margin_m):
            self.get_logger().error('the last evolved route in memory fails the safety check '
                                    'on the remembered map: not republished')
            self.memory.last_route = None
            return
        self._publish(route, stamp_ns)
        self.get_logger().info(
            f'republished the last evolved route from memory ({len(self.memory.attempts)} '
            f'attempts, {route.length_m:.2f} m), stamped with the attempt end it answers')

    def _publish_none(self, stamp_ns: int):
        """Say that no route was evolved for the next attempt: an empty path of that stamp."""
        self.memory.last_route = None
        self.route_pub.publish(conversions.path_message(
            np.zeros((0, 2)), stamp_ns / NANOSECONDS_PER_SECOND, self.odom_frame))
        self.routes_published += 1

    def _publish_proven(self, stamp_ns: int):
        """Publish the shortest driven path in memory that reached the goal, if any."""
        proven = [a.driven_path for a in self.memory.attempts
                  if a.reached_goal and len(a.driven_path) > 1]
        if proven:
            self.proven_pub.publish(conversions.path_message(
                min(proven, key=path_length), stamp_ns / NANOSECONDS_PER_SECOND, self.odom_frame))

    def _publish(self, route: EvolvedRoute, stamp_ns: int):
        self.route_pub.publish(conversions.path_message(
            route.via_points, stamp_ns / NANOSECONDS_PER_SECOND, self.odom_frame))
        self.routes_published += 1


def main(args=None) -> int:
    """Run the optimiser node; return 1 when the world, the mode or a parameter is invalid."""
    return run(Optimiser, 'optimiser', args)


if __name__ == '__main__':
    sys.exit(main())
