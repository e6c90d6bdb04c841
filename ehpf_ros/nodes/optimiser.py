"""
The ``optimiser`` node: remembers every attempt and evolves the route for the next one.

Subscribes ``odom`` and ``scan`` (both best effort, reliable in ``lockstep``),
``ehpf/projected_points`` (PoseArray), ``ehpf/path`` (Path) and ``ehpf/status`` (DiagnosticArray);
publishes ``ehpf/evolved_path`` (Path, transient local, depth 1). From the world file it takes only
what the robot knows before it moves: start, goal, bounds and its own radius, never the walls. On a
status that ends attempt k (once per k), or the planner's waiting status after the goal of attempt
k (repeated every second while it waits for the route, so that an optimiser down at the end still
hears of it), it waits for the path and projected points of that instant (stamp >= the status
stamp, at most ``attempt_data_timeout_s`` wall seconds), records the attempt, evolves a route
(:func:`ehpf_ros.learning.evolution.evolve_route`), publishes it stamped with the status stamp and
saves the memory file atomically. The memory (attempts, the attempt in progress, the map, the last
route) is also saved every ``save_every_scans`` integrated scans and when the node is destroyed. On
start-up the node loads it and republishes the last route at once for a late planner, if it still
passes the safety check on the remembered map, stamped with the attempt end it answers (the planner
takes a route only for the attempt end of the same stamp).

A stop that saves nothing (kill -9, a power cut) loses what came after the last save, and no
more: fewer than ``save_every_scans`` integrated scans of the map (with the scans still queued
or waiting for odometry), the path and projected points of the attempt in progress received
since (the planner sends both whole with every status, so a planner that runs on makes them
good), and an attempt end that was still waiting for them (at most ``attempt_data_timeout_s``).
An attempt end that came while the node was down is recorded if it is back while the planner
still waits for the route (the planner's ``route_timeout_s``, 60 s by default).
An attempt, once recorded, is saved before its route is evolved, marked so in the status text;
a node started from that file evolves the route again (the same route: same memory and seed).

Each scan that arrives goes into the sensed map from the pose of its stamp (interpolated between
the odometry around it) and its sensor's mount on the base. One newer than the odometry waits
for odometry at or after its stamp; when more than
:data:`ehpf_ros.nodes.scan_mapper.SCANS_WAITING` wait, the oldest is placed
with a pose extrapolated by at most ``max_pose_extrapolation_s`` or, failing that, left out
(counted in ``scans_left_out`` and logged). A scan lost on the way never arrives: the
subscription is best effort, as REP 2003 has sensor subscribers take it, so that a best-effort
driver is heard too (a reliable subscription would match none). A map of many overlapping scans
needs no particular one: what only a lost scan saw stays unknown until another scan sees it.
With ``lockstep`` (a simulator that publishes reliably and holds its time for the planner) both
are reliable: the map then holds every scan, and the routes do not depend on the machine.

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

from ehpf_ros.learning.evolution import evolve_route, NoSafeRouteError
from ehpf_ros.learning.routes import Mode, route_is_safe
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.attempt_ends import attempt_end, AttemptEnds
from ehpf_ros.nodes.memory_keeper import MemoryKeeper, NANOSECONDS_PER_SECOND
from ehpf_ros.nodes.optimiser_parameters import default_memory_file, evolution_settings, SETTINGS
from ehpf_ros.nodes.parameters import declare_settings
from ehpf_ros.nodes.qos import sensor_stream
from ehpf_ros.nodes.route_publisher import RoutePublisher
from ehpf_ros.nodes.runner import run
from ehpf_ros.nodes.scan_mapper import ScanMapper
from ehpf_ros.planning.status import PlannerStatus
from ehpf_ros.world.model import load_world

# Scans (and odoms) queued per subscription while a route is evolved: 5 s at 10 Hz; beyond
# that the oldest are dropped. Best effort unless in lockstep (the module docstring says why).
SCAN_QUEUE_DEPTH = 50
WARN_EVERY_S = 5.0  # [s] throttle of repeated warnings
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
        self.attempts = AttemptEnds(self.keeper)

        self.odom_frame = value['odom_frame']
        self.mapper = ScanMapper(self, self.memory.sensed_map, self.odom_frame,
                                 (value['laser_x_m'], value['laser_y_m'], value['laser_yaw_rad']),
                                 value['max_pose_extrapolation_s'], self.world.sensor,
                                 self.robot_radius_m, self._on_integrated,
                                 value['scan_noise_std_m'])
        self._pending_timer = None  # bounds the wait of the pending attempt end
        self._resume_timer = None  # evolves a route that a stop of the node interrupted
        # Steady: the wait it times (the planner's last messages of an attempt in transit) is
        # wall time, whatever clock the robot's stamps come from.
        self._wall_clock = RosClock(clock_type=ClockType.STEADY_TIME)

        self.routes = RoutePublisher(self, self.odom_frame)
        # odom first: the odometry of a scan's instant is published just before the scan.
        sensors = sensor_stream(SCAN_QUEUE_DEPTH, reliable=value['lockstep'])
        self.create_subscription(Odometry, 'odom', self.mapper.add_odometry, sensors)
        self.create_subscription(LaserScan, 'scan', self.mapper.add_scan, sensors)
        self.create_subscription(PoseArray, 'ehpf/projected_points', self._on_points, 10)
        self.create_subscription(Path, 'ehpf/path', self._on_path, 10)
        self.create_subscription(DiagnosticArray, 'ehpf/status', self._on_status, 10)

        stamp_ns = self.attempts.last_stamp_ns
        self.routes.publish_proven(self.memory.attempts, stamp_ns)
        if self.attempts.unevolved() is not None:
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

    def _on_integrated(self):
        """Note that a scan went into the map; save every ``save_every_scans``."""
        self.keeper.dirty = True
        if self.mapper.scans_integrated % self.save_every_scans == 0:
            self.save()

    # --- the attempt ----------------------------------------------------------------------

    def _on_path(self, msg: Path):
        if self.attempts.add_path(conversions.nanoseconds_from_stamp(msg.header.stamp),
                                  conversions.points_from_path(msg)):
            self._finish(timed_out=False)

    def _on_points(self, msg: PoseArray):
        if self.attempts.add_points(conversions.nanoseconds_from_stamp(msg.header.stamp),
                                    conversions.points_from_pose_array(msg)):
            self._finish(timed_out=False)

    def _on_status(self, msg: DiagnosticArray):
        status = conversions.status_from_message(msg)
        if status is None:
            return
        stamp_ns = conversions.nanoseconds_from_stamp(msg.header.stamp)
        last = self.attempts.start_new_run(status, stamp_ns)
        if last is not None:
            self.get_logger().info(
                f'attempt {status.attempt} at {status.stamp_s:.3f} s comes before the last '
                f'attempt end handled (attempt {last[0]} at '
                f'{last[1] / NANOSECONDS_PER_SECOND:.3f} s): a new run; its attempts add to the '
                'memory')
        status = attempt_end(status)
        if status is None or not self.attempts.is_new_end(status):
            return
        if self.attempts.pending is not None:
            self._finish(timed_out=True)
        if self.attempts.await_data(status, stamp_ns):
            self._finish(timed_out=False)
        else:
            self._pending_timer = self.create_timer(
                max(self.attempt_data_timeout_s, 1e-3), self._on_pending_timeout,
                clock=self._wall_clock)

    def _on_pending_timeout(self):
        if self.attempts.pending is not None:
            self._finish(timed_out=True)

    def _finish(self, timed_out: bool):
        """Record the pending attempt, evolve the next route, publish it and save."""
        if self._pending_timer is not None:
            self._pending_timer.cancel()
            self.destroy_timer(self._pending_timer)
            self._pending_timer = None
        status, stamp_ns = self.attempts.record()
        if timed_out:
            self.get_logger().warning(
                f'the path or projected points of attempt {status.attempt} at '
                f'{status.stamp_s:.3f} s did not arrive within {self.attempt_data_timeout_s:g} '
                's: recording the latest ones received')
        # On disk before the route is evolved (the GA takes most of a second), marked so: a
        # stop of the node in between loses no attempt, and the restarted node evolves that
        # route.
        self.save()
        self.routes.publish_proven(self.memory.attempts, stamp_ns)
        self._evolve_and_save(status, stamp_ns)

    def _resume_evolution(self):
        """Evolve, publish and save the route of the attempt end the memory marks unevolved."""
        self._resume_timer.cancel()
        self.destroy_timer(self._resume_timer)
        self._resume_timer = None
        unevolved = self.attempts.unevolved()
        if unevolved is None:
            return  # a status of a new run came first and was handled
        status, stamp_ns = unevolved
        self.get_logger().warning(
            f'the node stopped while evolving the route after attempt {status.attempt} at '
            f'{stamp_ns / NANOSECONDS_PER_SECOND:.3f} s: evolving it again')
        self._evolve_and_save(status, stamp_ns)

    def _evolve_and_save(self, status: PlannerStatus, stamp_ns: int):
        try:
            self._evolve(status, stamp_ns)
        finally:
            self.attempts.evolved(status, stamp_ns)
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
        self.routes.publish_route(route.via_points, stamp_ns)
        if route.hard_margin_m < self.settings.hard_margin_m:
            self.get_logger().warn(
                f'attempt {status.attempt}: the route keeps only {route.hard_margin_m:.3f} m '
                f'beyond the robot radius, less than hard_margin_m '
                f'({self.settings.hard_margin_m} m): the way the robot drove to the goal is no '
                'wider there')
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
        self.routes.publish_route(route.via_points, stamp_ns)
        self.get_logger().info(
            f'republished the last evolved route from memory ({len(self.memory.attempts)} '
            f'attempts, {route.length_m:.2f} m), stamped with the attempt end it answers')

    def _publish_none(self, stamp_ns: int):
        """Say that no route was evolved for the next attempt: an empty path of that stamp."""
        self.memory.last_route = None
        self.routes.publish_route(np.zeros((0, 2)), stamp_ns)


def main(args=None) -> int:
    """Run the optimiser node; return 1 when the world, the mode or a parameter is invalid."""
    return run(Optimiser, 'optimiser', args)


if __name__ == '__main__':
    sys.exit(main())
