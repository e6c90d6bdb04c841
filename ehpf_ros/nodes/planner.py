"""
The ``planner`` node: local harmonic fields on each scan (EHPF's first attempt), then routes.

Subscribes ``odom`` (Odometry in ``odom_frame``, at any rate: the pose at a scan's stamp is
interpolated between the odometry around it, :class:`ehpf_ros.nodes.pose_buffer.PoseBuffer`),
``scan`` (any LaserScan: its own angles and range limits, its sensor where TF or the laser_*
parameters put it on the base; best effort, reliable in ``lockstep``), ``goal_pose``
(PoseStamped; without one the goal comes from the ``world`` parameter), ``ehpf/evolved_path``,
``ehpf/proven_path`` (Path, latched, from the optimiser) and ``simulator/lockstep``
(Bool, latched: the simulator's ``lockstep``; one that differs from its own is logged as an
error, saying what goes wrong, and kept in ``lockstep_mismatch``). Publishes ``cmd_vel`` (Twist:
exactly one for every scan it processes, zero when stopped, waiting or refusing the input),
``ehpf/local_path`` (the current segment), ``ehpf/path`` (the attempt so far: the poses it
drove through), ``ehpf/projected_points`` (this attempt's q_p), ``ehpf/local_field``
(OccupancyGrid, after each local solve) and ``ehpf/status`` (DiagnosticArray of a
PlannerStatus), all in ``odom_frame``. Calls the ``reset_service`` (Trigger) between attempts.
Every decision is taken by :class:`ehpf_ros.planning.navigator.Navigator`, which knows the world's
goal, robot radius, sensor and bounds, never its walls.

A scan whose odometry has not come yet waits for odometry at or after its stamp (at most
``ODOM_WAIT_S`` wall seconds, or until a newer scan comes) and is then planned on with a pose
extrapolated by at most ``max_pose_extrapolation_s``, or refused; a scan stamped more than
``odom_timeout_s`` after the newest odometry is refused at once (stale odometry). Refused means
a zero twist and ``invalid_input`` with the reason. Only message stamps are compared, so the
robot's clock may be simulated or the wall clock, with or without ``/clock``.

Between attempts (attempt k reached the goal, k < ``attempts``) it calls the reset service
asynchronously and leaves the goal scan unanswered until the response (so a lockstep simulator
holds the world still), then waits at most ``route_timeout_s`` wall seconds for an evolved path
stamped with the instant the goal was reached (the optimiser stamps its answer with the status
it answers, so a route of an earlier run or attempt is never taken for this one), holding the
next scan unanswered in lockstep (answering zero otherwise). Attempt k + 1 follows that route
if it passes the clearance check on the planner's own map; an empty path (the optimiser found
no route), a refused route or none at all means the known way: the best path that reached the
goal, and what the scans showed free.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.exceptions import InvalidServiceNameException
from rclpy.node import Node
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from ehpf_ros.field.harmonic import solver_notice
from ehpf_ros.learning.clearance import CHECK_MARGIN_M, HARD_MARGIN_M, WALL_MARGIN_M
from ehpf_ros.learning.routes import Mode
from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.parameters import declare_settings, MOUNT_SETTINGS, Setting
from ehpf_ros.nodes.pose_buffer import MAX_EXTRAPOLATION_S, PoseBuffer
from ehpf_ros.nodes.qos import LATCHED, sensor_stream
from ehpf_ros.nodes.runner import run
from ehpf_ros.nodes.transforms import SensorMount
from ehpf_ros.planning.control import ControllerConfig
from ehpf_ros.planning.local_planner import PlannerConfig
from ehpf_ros.planning.navigator import (EXPLORE_BUDGET, GOAL_TOLERANCE_M, MAX_BETS, Navigator,
                                         NavigatorConfig, PROGRESS_TIMEOUT_S, Step)
from ehpf_ros.planning.projection import GAConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.frames import scan_in_base_frame, sensor_of_scan
from ehpf_ros.world.model import load_world
from ehpf_ros.world.scan import clean_ranges, fill_invalid_returns

ODOM_WAIT_S = 2.0  # [s] wall time a scan waits for odometry at or after its stamp
# [s] stamps this close are one instant: seconds as float64 round a stamp by a nanosecond.
SAME_INSTANT_S = 1e-6
ODOM_TIMEOUT_S = 0.5  # [s] default of odom_timeout_s
# Odometry is a sensor stream (best effort matches reliable and best-effort publishers alike),
# deep enough for a fast odometry while a scan is being planned on.
ODOM_STREAM = sensor_stream(50)
TIMER_PERIOD_S = 0.05  # [s] wall period of the timer that bounds the waits
_GA = GAConfig()
_CONTROL = ControllerConfig()

SETTINGS = {
    'world': Setting('two_walls', 'world whose goal, robot radius, sensor and bounds the planner '
                     'takes (never its walls): a name under config/worlds/ or a YAML path'),
    'odom_frame': Setting('odom', 'frame of the odometry it plans with, of goal_pose and of '
                          'everything it publishes; the world file\'s goal is taken in it'),
    'max_pose_extrapolation_s': Setting(MAX_EXTRAPOLATION_S, "how far beyond the odometry "
                                        "received a scan's pose may be extrapolated, once it "
                                        'has waited for odometry of its instant [s]', 0.0,
                                        1.0),
    'odom_timeout_s': Setting(ODOM_TIMEOUT_S, 'a scan stamped this much later than the newest '
                              'odometry stops the robot: the odometry is stale [s]', 0.01,
                              3600.0),
    **MOUNT_SETTINGS,
    'attempts': Setting(3, 'attempts in all; after reaching the goal the world is reset and the '
                        'next attempt follows the evolved route', 1, 1000),
    'first_attempt': Setting(1, 'number of the first attempt this planner runs (at most '
                             'attempts): a planner restarted in the middle of a run goes on '
                             'counting from the attempt it takes over, as the optimiser counts '
                             'them', 1, 1000),
    'lockstep': Setting(False, 'the simulator runs lockstep: take the scans reliably (it waits '
                        'for the answer to each) and between attempts hold them unanswered so '
                        'that its time stands still'),
    'goal_tolerance_m': Setting(GOAL_TOLERANCE_M, 'distance to the goal at which it counts as '
                                'reached [m]', 0.01, 2.0),
    'max_linear_speed_mps': Setting(_CONTROL.max_linear_mps, 'largest forward speed commanded '
                                    '[m/s]', 0.01, 5.0),
    'max_angular_speed_radps': Setting(_CONTROL.max_angular_radps, 'largest turn rate '
                                       'commanded [rad/s]', 0.05, 10.0),
    'lookahead_m': Setting(_CONTROL.lookahead_m, 'pure pursuit look-ahead distance [m]', 0.02,
                           2.0),
    'wall_margin_m': Setting(WALL_MARGIN_M, 'clearance kept from sensed walls beyond the robot '
                             'radius by every local field segment [m]', 0.0, 0.5),
    'hard_margin_m': Setting(HARD_MARGIN_M, 'clearance beyond the robot radius below which '
                             'no route is planned (the optimiser\'s hard_margin_m) [m]', 0.0,
                             0.5),
    'check_margin_m': Setting(CHECK_MARGIN_M, 'clearance beyond the robot radius an evolved '
                              'route must keep on the planner\'s map to be followed (at most '
                              'hard_margin_m) [m]', 0.0, 0.5),
    'mode': Setting('explore', "the optimiser's mode: 'explore' (routes may bet on unseen "
                    "space) or 'conservative' (sensed free space only)"),
    'explore_budget': Setting(EXPLORE_BUDGET, 'explore: a bet on unseen space is given up for '
                              'the known way once the distance driven plus the known way on '
                              'exceeds (1 + this) times the best proven length [fraction]',
                              0.0, 10.0),
    'max_bets': Setting(MAX_BETS, 'explore: routes through unseen space one attempt takes up '
                        'at most', 0, 100),
    'ga_population': Setting(_GA.population, 'individuals of the q_p genetic algorithms', 2,
                             10000),
    'ga_crossover': Setting(_GA.crossover, 'crossover probability of the q_p genetic '
                            'algorithms', 0.0, 1.0),
    'ga_mutation': Setting(_GA.mutation, 'per-bit mutation probability of the q_p genetic '
                           'algorithms', 0.0, 1.0),
    'ga_generations': Setting(_GA.generations, 'generations of the q_p genetic algorithms', 1,
                              10000),
    'seed': Setting(0, 'seed of the q_p genetic algorithms', 0, 2 ** 31 - 1),
    'progress_timeout_s': Setting(PROGRESS_TIMEOUT_S, 'simulated seconds without progress '
                                  'along a segment before it is STUCK and tries another '
                                  'frontier [s]', 0.5, 3600.0),
    'route_timeout_s': Setting(60.0, 'wall seconds to wait for the reset response and then '
                               'for the evolved route between attempts [s]', 0.1, 3600.0),
    'reset_service': Setting('simulator/reset', 'Trigger service that resets the world '
                             'between attempts'),
}


class Phase(enum.Enum):
    """Where the node is in the attempt cycle (the navigator holds the planning state)."""

    RUNNING = 'running'  # scans are answered by the navigator
    RESETTING = 'resetting'  # the goal scan is held until the reset service answers
    WAITING_FOR_ROUTE = 'waiting_for_route'  # scans held (lockstep) or answered with zero


class Planner(Node):
    """The planner node; keyword arguments (context, namespace, overrides) go to Node."""

    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        value = declare_settings(self, SETTINGS)
        self.world = load_world(value['world'])
        self.lockstep = value['lockstep']
        self.route_timeout_s = value['route_timeout_s']
        self.odom_frame = value['odom_frame']
        self.odom_timeout_s = value['odom_timeout_s']
        self.poses = PoseBuffer(value['max_pose_extrapolation_s'])
        self.mount = SensorMount(self, (value['laser_x_m'], value['laser_y_m'],
                                        value['laser_yaw_rad']))
        self.base_frame = ''  # the odometry's child frame, once odometry came
        self._bad_odom = None  # (stamp [s], why) of non-finite odometry newer than the poses
        try:
            mode = Mode.parse(value['mode'])
        except ValueError as error:
            raise ValueError(f'parameter mode: {error}') from None
        if value['check_margin_m'] > value['hard_margin_m']:
            raise ValueError(f"parameter check_margin_m ({value['check_margin_m']} m) exceeds "
                             f"hard_margin_m ({value['hard_margin_m']} m)")
        config = NavigatorConfig(
            planner=PlannerConfig(wall_margin_m=value['wall_margin_m'], ga=GAConfig(
                population=value['ga_population'], crossover=value['ga_crossover'],
                mutation=value['ga_mutation'], generations=value['ga_generations'],
                seed=value['seed'])),
            controller=ControllerConfig(max_linear_mps=value['max_linear_speed_mps'],
                                        max_angular_radps=value['max_angular_speed_radps'],
                                        lookahead_m=value['lookahead_m']),
            attempts=value['attempts'], goal_tolerance_m=value['goal_tolerance_m'],
            progress_timeout_s=value['progress_timeout_s'], route_mode=mode,
            hard_margin_m=value['hard_margin_m'], check_margin_m=value['check_margin_m'],
            explore_budget=value['explore_budget'], max_bets=value['max_bets'])
        self.navigator = Navigator(RobotModel.of(self.world), config)
        if value['first_attempt'] > value['attempts']:
            raise ValueError(f"parameter first_attempt ({value['first_attempt']}) exceeds "
                             f"attempts ({value['attempts']})")
        # Numbering only: the attempt it takes over starts as any attempt without a route does.
        self.navigator.attempt = value['first_attempt']
        self.phase = Phase.RUNNING
        self.latencies_ms: list[float] = []  # scan arrival -> its cmd_vel, wall [ms]
        # Per scan answered by the navigator: (latency [ms], its StageTimes, planned on it).
        self.scan_timings: list[tuple[float, object, bool]] = []
        self.cmd_count = 0
        self._pending = None  # (scan, arrival wall [s]) waiting for its odometry
        self._held = None  # (scan, arrival wall [s]) unanswered between attempts (lockstep)
        self._goal_stamp_s = 0.0
        self._deadline_s = math.inf  # wall [s] that bounds the current wait
        self._route = None  # (points (M, 2), stamp [s]) of the last evolved path
        self.simulator_lockstep: bool | None = None  # as the simulator says, once it has
        self.lockstep_mismatch = ''  # why the two lockstep settings disagree; '' if they do not

        # Odometry first: the executor then takes the odometry of an instant before its scan.
        self.create_subscription(Odometry, 'odom', self._on_odom, ODOM_STREAM)
        # In lockstep the simulator waits for the answer to every scan: reliable, so that a
        # lost scan is sent again by DDS rather than stalling it (it publishes reliably).
        self.create_subscription(LaserScan, 'scan', self._on_scan,
                                 sensor_stream(reliable=self.lockstep))
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        self.create_subscription(Path, 'ehpf/evolved_path', self._on_route, LATCHED)
        self.create_subscription(Path, 'ehpf/proven_path', self._on_proven, LATCHED)
        self.create_subscription(Bool, 'simulator/lockstep', self._on_simulator_lockstep,
                                 LATCHED)
        self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.local_path_pub = self.create_publisher(Path, 'ehpf/local_path', 10)
        self.path_pub = self.create_publisher(Path, 'ehpf/path', 10)
        self.points_pub = self.create_publisher(PoseArray, 'ehpf/projected_points', 10)
        self.field_pub = self.create_publisher(OccupancyGrid, 'ehpf/local_field', 10)
        self.status_pub = self.create_publisher(DiagnosticArray, 'ehpf/status', 10)
        try:
            self.reset_client = self.create_client(Trigger, value['reset_service'])
        except InvalidServiceNameException as error:
            raise ValueError(f'parameter reset_service: {error}') from None
        # On the steady clock: the waits it bounds are genuinely wall time (odometry on its way,
        # the reset service and the optimiser computing), whatever clock the robot runs on.
        self._timer = self.create_timer(TIMER_PERIOD_S, self._on_timer,
                                        clock=RosClock(clock_type=ClockType.STEADY_TIME))
        goal = self.world.goal
        self.get_logger().info(
            f"world '{self.world.name}': goal ({goal[0]:.2f}, {goal[1]:.2f}), robot radius "
            f'{self.world.robot_radius_m:g} m, sensor {self.world.sensor.range_m:g} m, '
            f'{value["attempts"]} attempts{", lockstep" if self.lockstep else ""}')
        if self.navigator.goal is None:
            self.get_logger().error(self.navigator.message)
        # The field solver is the planner's, but only a node's logger reaches /rosout.
        notice = solver_notice()
        if notice is not None:
            self.get_logger().warning(notice)

    # --- inputs -------------------------------------------------------------------------

    def _on_odom(self, msg: Odometry):
        frame, child = conversions.odometry_frames(msg)
        stamp_s = conversions.seconds_from_stamp(msg.header.stamp)
        pose = conversions.pose_from_odometry(msg)
        if frame not in ('', self.odom_frame):
            self._bad_odom = (stamp_s, f"odometry at {stamp_s:.3f} s in frame '{frame}' "
                              f"ignored: expected '{self.odom_frame}' (odom_frame)")
        elif self.poses.add(stamp_s, pose):
            self.base_frame = child or self.base_frame
            self._bad_odom = None
        else:
            self._bad_odom = (stamp_s, f'odometry at {stamp_s:.3f} s is not a finite pose '
                              f'{tuple(pose.tolist())}')
        if self._pending is not None and self._odom_reached(self._stamp(self._pending[0])):
            scan, arrival = self._pending
            self._pending = None
            self._resolve(scan, arrival)

    def _odom_reached(self, stamp: float) -> bool:
        """Tell whether odometry at or after ``stamp`` came (a good one, or a bad one)."""
        return self.poses.newest_s >= stamp or (self._bad_odom is not None
                                                and self._bad_odom[0] >= stamp)

    def _on_scan(self, msg: LaserScan):
        arrival = time.monotonic()
        if self.phase is not Phase.RUNNING:
            if self.lockstep:
                self._held = (msg, arrival)  # answered when the next attempt begins
            else:
                self._publish_command((0.0, 0.0), arrival)
            return
        self._match(msg, arrival)

    def _match(self, msg: LaserScan, arrival: float):
        """Process a scan with the pose of its stamp, or keep it until odometry reaches it."""
        if self._pending is not None:
            # A newer scan came first: the one waiting goes on with what there is.
            scan, waited_since = self._pending
            self._pending = None
            self._resolve(scan, waited_since)
        stamp = self._stamp(msg)
        if self._odom_reached(stamp):
            self._resolve(msg, arrival)
        elif len(self.poses) and stamp - self.poses.newest_s > self.odom_timeout_s:
            self._refuse(msg, arrival, f'odometry is stale: the newest is '
                         f'{stamp - self.poses.newest_s:.3f} s older than the scan of '
                         f'{stamp:.3f} s (odom_timeout_s {self.odom_timeout_s:g} s); stopping')
        else:
            self._pending = (msg, arrival)

    def _resolve(self, msg: LaserScan, arrival: float):
        """Process a scan with its pose from the odometry kept, or refuse it saying why."""
        stamp = self._stamp(msg)
        if self._bad_odom is not None and self._bad_odom[0] >= stamp:
            self._refuse(msg, arrival, f'{self._bad_odom[1]}: scan of {stamp:.3f} s ignored, '
                         'stopping')
            return
        lookup = self.poses.lookup(stamp)
        if lookup.found:
            self._process(msg, lookup.pose, arrival)
        else:
            self._refuse(msg, arrival, f'{lookup.reason}; stopping')

    def _refuse(self, msg: LaserScan, arrival: float, reason: str):
        stamp = self._stamp(msg)
        step = self.navigator.refuse(stamp, reason)
        self._publish_step(step, stamp)
        self._publish_command(step.command, arrival)

    def _on_goal(self, msg: PoseStamped):
        goal = conversions.goal_from_pose_stamped(msg)
        frame = conversions.frame_of(msg)
        if frame not in ('', self.odom_frame):
            step = self.navigator.refuse(self._now_s(), f"goal_pose in frame '{frame}' refused: "
                                         f"expected '{self.odom_frame}'")
        else:
            step = self.navigator.set_goal(goal, self._now_s())
        self._publish_step(step, self._now_s())

    def _on_route(self, msg: Path):
        self._route = (conversions.points_from_path(msg),
                       conversions.seconds_from_stamp(msg.header.stamp))
        self._try_route()

    def _on_proven(self, msg: Path):
        """Keep the optimiser's best proven path: the known way survives a planner restart."""
        if self.navigator.add_proven_path(conversions.points_from_path(msg)):
            self.get_logger().info(f'proven path of {len(msg.poses)} poses from the optimiser')

    def _on_simulator_lockstep(self, msg: Bool):
        """Compare the simulator's lockstep with this planner's; say what a mismatch breaks."""
        self.simulator_lockstep = conversions.flag_from_message(msg)
        if self.simulator_lockstep == self.lockstep:
            self.lockstep_mismatch = ''
            return
        if self.simulator_lockstep:
            effect = ('this planner takes the scans best effort, so a lost one holds simulated '
                      'time for lockstep_timeout_s, and it answers them between attempts, so '
                      'time runs on while the world is reset and the route evolved: results '
                      "depend on the machine's load")
        else:
            effect = ('this planner holds its scans unanswered between attempts, which does not '
                      'stop a simulator that is not waiting: its time runs on')
        self.lockstep_mismatch = (
            f'the simulator runs with lockstep {self.simulator_lockstep} but this planner with '
            f'lockstep {self.lockstep}: {effect}; set the same lockstep on both')
        self.get_logger().error(self.lockstep_mismatch)

    def _on_timer(self):
        now = time.monotonic()
        if self._pending is not None and now - self._pending[1] > ODOM_WAIT_S:
            # No odometry at or after the scan's instant within the wait: extrapolate, or stop.
            scan, arrival = self._pending
            self._pending = None
            self._resolve(scan, arrival)
        if now < self._deadline_s:
            return
        if self.phase is Phase.RESETTING:
            self.get_logger().error(f'no answer from the reset service within '
                                    f'{self.route_timeout_s:g} s: going on without a reset')
            self._after_reset()
        elif self.phase is Phase.WAITING_FOR_ROUTE:
            self.get_logger().warning(f'no evolved route within {self.route_timeout_s:g} s: '
                                      f'attempt {self.navigator.attempt + 1} explores as '
                                      'attempt 1 did')
            self._begin_attempt(None)

    # --- one scan -----------------------------------------------------------------------

    def _process(self, msg: LaserScan, pose: np.ndarray, arrival: float):
        stamp = self._stamp(msg)
        if conversions.declared_beam_count(msg) is None:
            self._refuse(msg, arrival, f'scan at {stamp:.3f} s refused: angle_min '
                         f'{msg.angle_min:g}, angle_max {msg.angle_max:g} and angle_increment '
                         f'{msg.angle_increment:g} rad declare no beams for its '
                         f'{len(msg.ranges)} ranges; stopping')
            return
        angles, ranges, sensor = self._scan_at_base(msg)
        if sensor is not None and sensor != self.navigator.robot.sensor:
            self.get_logger().info(f'the scans show a sensor of {sensor.range_m:.3f} m, field of '
                                   f'view {math.degrees(sensor.fov_rad):.1f} deg, '
                                   f'{sensor.beams} beams (world file: '
                                   f'{self.world.sensor.range_m:g} m, '
                                   f'{math.degrees(self.world.sensor.fov_rad):g} deg)')
            self.navigator.robot = dataclasses.replace(self.navigator.robot, sensor=sensor)
        step = self.navigator.step(stamp, pose, angles, ranges)
        self._publish_step(step, stamp)
        if (step.attempt_ended and self.navigator.state is PlannerState.GOAL_REACHED
                and self.navigator.more_attempts):
            self._held = (msg, arrival)
            self._start_reset(stamp)
            return
        self._publish_command(step.command, arrival)
        self.scan_timings.append((self.latencies_ms[-1], step.times, bool(step.plans)))

    def _scan_at_base(self, msg: LaserScan):
        """
        Return a scan's beam angles and ranges as seen from the base, and the sensor they show.

        The message's own geometry (angles from angle_min and angle_increment, range limits),
        cleaned (REP 117), short runs of invalid beams between close returns filled in
        (:func:`ehpf_ros.planning.local_problem.fill_invalid_returns`), then moved to the base
        frame by the sensor's mount. A scan whose ranges disagree with its declared angles goes to
        the navigator as it is, which refuses it and says why (sensor None).
        """
        angles = conversions.declared_scan_angles(msg)
        ranges = conversions.ranges_from_scan(msg)
        if len(angles) != len(ranges) or len(ranges) == 0:
            return angles, ranges, None
        range_min, range_max = conversions.scan_range_limits(msg)
        sensor_range = min(self.world.sensor.range_m, range_max)
        ranges = fill_invalid_returns(angles, clean_ranges(ranges, range_min, sensor_range),
                                      2.0 * self.world.robot_radius_m)
        mount = self.mount.of(self.base_frame, conversions.frame_of(msg))
        angles, ranges, _ = scan_in_base_frame(angles, ranges, mount, sensor_range)
        sensor = sensor_of_scan(self.world.sensor, conversions.scan_increment(msg), len(ranges),
                                range_max, mount)
        return angles, ranges, sensor

    def _publish_command(self, command, arrival: float):
        self.cmd_pub.publish(conversions.twist_message(*command))
        self.cmd_count += 1
        self.latencies_ms.append((time.monotonic() - arrival) * 1e3)

    def _publish_step(self, step: Step, stamp: float):
        """Publish what a navigator step produced, and log its lines."""
        for plan in step.plans:
            if plan.field is not None:
                grid = plan.field.grid
                self.field_pub.publish(conversions.field_grid_message(
                    plan.field.potential, grid.resolution, grid.origin, stamp, self.odom_frame))
        if step.segment is not None:
            self.local_path_pub.publish(conversions.path_message(step.segment, stamp,
                                                                 self.odom_frame))
        if step.statuses:
            # Path and points first: whoever acts on an attempt-ending status finds them in.
            self.path_pub.publish(conversions.path_message(self.navigator.driven_path, stamp,
                                                           self.odom_frame))
            self.points_pub.publish(conversions.pose_array_message(
                self.navigator.projected_points, stamp, self.odom_frame))
            for status in step.statuses:
                self.status_pub.publish(conversions.status_message(status))
        logger = self.get_logger()
        for level, text in step.logs:
            # One call site per severity: rclpy refuses to change it at a site.
            if level == 'debug':
                logger.debug(text)
            elif level == 'info':
                logger.info(text)
            elif level == 'warn':
                logger.warning(text)
            else:
                logger.error(text)

    # --- between attempts ---------------------------------------------------------------

    def _start_reset(self, stamp: float):
        self.phase = Phase.RESETTING
        self._goal_stamp_s = stamp
        self._deadline_s = time.monotonic() + self.route_timeout_s
        if not self.reset_client.service_is_ready():
            self.get_logger().error(f"reset service '{self.reset_client.srv_name}' is not "
                                    'available: the next attempt starts where the robot is')
            self._after_reset()
            return
        self.reset_client.call_async(Trigger.Request()).add_done_callback(self._on_reset)

    def _on_reset(self, future):
        if self.phase is not Phase.RESETTING:
            return  # timed out before; already going on
        result = future.result()
        if result is None or not result.success:
            self.get_logger().error(f'the reset failed: {getattr(result, "message", "")}')
        else:
            self.get_logger().info(f'reset: {result.message}')
        self._after_reset()

    def _after_reset(self):
        """Answer the goal scan, then wait for the route."""
        if self._held is not None:
            self._publish_command((0.0, 0.0), self._held[1])
            self._held = None
        self.phase = Phase.WAITING_FOR_ROUTE
        self._deadline_s = time.monotonic() + self.route_timeout_s
        self._publish_step(self.navigator.wait_for_route(self._goal_stamp_s), self._goal_stamp_s)
        self._try_route()

    def _try_route(self):
        if self.phase is not Phase.WAITING_FOR_ROUTE or self._route is None:
            return
        points, stamp = self._route
        if abs(stamp - self._goal_stamp_s) <= SAME_INSTANT_S:
            # An empty path says: no evolved route for this attempt (the known way then).
            self._begin_attempt(points if len(points) else None)
        else:
            self.get_logger().info(
                f'a route stamped {stamp:.3f} s is not the answer to this attempt\'s end at '
                f'{self._goal_stamp_s:.3f} s (an earlier run or attempt): still waiting')

    def _begin_attempt(self, route):
        self.phase = Phase.RUNNING
        self._deadline_s = math.inf
        stamp = self.navigator.last_stamp_s or 0.0
        self._publish_step(self.navigator.begin_attempt(route, stamp), stamp)
        if self._held is not None:
            scan, arrival = self._held
            self._held = None
            self._match(scan, arrival)

    # --- helpers ------------------------------------------------------------------------

    @staticmethod
    def _stamp(msg) -> float:
        return conversions.seconds_from_stamp(msg.header.stamp)

    def _now_s(self) -> float:
        """Return the stamp of the last scan used, or the node clock's time before any."""
        # Statuses follow the scans' stamps (the robot's clock); before the first scan the
        # node's clock (simulated time with use_sim_time) is the only time there is.
        if self.navigator.last_stamp_s is not None:
            return self.navigator.last_stamp_s
        return self.get_clock().now().nanoseconds / 1e9


def main(args=None) -> int:
    """Run the planner node; return 1 when the world or a parameter is invalid."""
    return run(Planner, 'planner', args)


if __name__ == '__main__':
    sys.exit(main())
