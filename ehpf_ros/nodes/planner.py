"""
The ``planner`` node: local harmonic fields on each scan (EHPF's first attempt), then routes.

Subscribes ``odom`` (first, so that the odometry of a scan's instant is in before the scan),
``scan``, ``goal_pose`` (PoseStamped; without one the goal comes from the ``world`` parameter),
``ehpf/evolved_path`` and ``ehpf/proven_path`` (Path, latched, from the optimiser). Publishes
``cmd_vel`` (Twist: exactly one for every scan it processes, zero when stopped, waiting or
refusing the input), ``ehpf/local_path`` (the current segment), ``ehpf/path`` (the attempt so
far: the odom poses it drove through), ``ehpf/projected_points`` (this attempt's q_p),
``ehpf/local_field`` (OccupancyGrid, after each local solve) and ``ehpf/status``
(DiagnosticArray of a PlannerStatus). Calls the ``reset_service`` (Trigger) between attempts.
Every decision is taken by :class:`ehpf_ros.navigator.Navigator`, which knows the world's goal,
robot radius, sensor and bounds, never its walls.

Between attempts (attempt k reached the goal, k < ``attempts``) it calls the reset service
asynchronously and leaves the goal scan unanswered until the response (so a lockstep simulator
holds the world still), then waits at most ``route_timeout_s`` wall seconds for an evolved path
stamped no earlier than the goal, holding the next scan unanswered in lockstep (answering zero
otherwise). Attempt k + 1 follows that route if it passes the clearance check on the planner's
own map; an empty path (the optimiser found no route), a refused route or none at all means
the known way: the best path that reached the goal, and what the scans showed free.
"""

from __future__ import annotations

import enum
import math
import sys
import time
from collections import OrderedDict

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Trigger

from ehpf_ros import conversions
from ehpf_ros.control import ControllerConfig
from ehpf_ros.local_planner import PlannerConfig
from ehpf_ros.clearance import CHECK_MARGIN_M, HARD_MARGIN_M, WALL_MARGIN_M
from ehpf_ros.evolution import Mode
from ehpf_ros.navigator import (EXPLORE_BUDGET, GOAL_TOLERANCE_M, MAX_BETS, Navigator,
                                NavigatorConfig, PROGRESS_TIMEOUT_S, RobotModel, Step)
from ehpf_ros.nodes.parameters import declare_settings, Setting
from ehpf_ros.nodes.runner import run
from ehpf_ros.projection import GAConfig
from ehpf_ros.status import PlannerState
from ehpf_ros.world import load_world

ODOM_FRAME = 'odom'
ODOM_KEPT = 50  # odometry messages kept to match scans by stamp
ODOM_WAIT_S = 2.0  # [s] wall time a scan waits for the odometry of its stamp
TIMER_PERIOD_S = 0.05  # [s] wall period of the timer that bounds the waits
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
_GA = GAConfig()
_CONTROL = ControllerConfig()

SETTINGS = {
    'world': Setting('two_walls', 'world whose goal, robot radius, sensor and bounds the planner '
                     'takes (never its walls): a name under config/worlds/ or a YAML path'),
    'attempts': Setting(3, 'attempts in all; after reaching the goal the world is reset and the '
                        'next attempt follows the evolved route', 1, 1000),
    'lockstep': Setting(False, 'the simulator runs lockstep: between attempts hold the scans '
                        'unanswered so that its time stands still'),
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
        self.phase = Phase.RUNNING
        self.latencies_ms: list[float] = []  # scan arrival -> its cmd_vel, wall [ms]
        # Per scan answered by the navigator: (latency [ms], its StageTimes, planned on it).
        self.scan_timings: list[tuple[float, object, bool]] = []
        self.cmd_count = 0
        self._odoms: OrderedDict[float, np.ndarray] = OrderedDict()  # stamp -> pose
        self._pending = None  # (scan, arrival wall [s]) waiting for its odometry
        self._held = None  # (scan, arrival wall [s]) unanswered between attempts (lockstep)
        self._goal_stamp_s = 0.0
        self._deadline_s = math.inf  # wall [s] that bounds the current wait
        self._route = None  # (points (M, 2), stamp [s]) of the last evolved path

        # Odometry first: the executor then takes the odometry of an instant before its scan.
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.create_subscription(LaserScan, 'scan', self._on_scan, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        self.create_subscription(Path, 'ehpf/evolved_path', self._on_route, LATCHED)
        self.create_subscription(Path, 'ehpf/proven_path', self._on_proven, LATCHED)
        self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.local_path_pub = self.create_publisher(Path, 'ehpf/local_path', 10)
        self.path_pub = self.create_publisher(Path, 'ehpf/path', 10)
        self.points_pub = self.create_publisher(PoseArray, 'ehpf/projected_points', 10)
        self.field_pub = self.create_publisher(OccupancyGrid, 'ehpf/local_field', 10)
        self.status_pub = self.create_publisher(DiagnosticArray, 'ehpf/status', 10)
        self.reset_client = self.create_client(Trigger, value['reset_service'])
        # On the steady clock: the waits it bounds are in wall time, whatever use_sim_time.
        self._timer = self.create_timer(TIMER_PERIOD_S, self._on_timer,
                                        clock=RosClock(clock_type=ClockType.STEADY_TIME))
        goal = self.world.goal
        self.get_logger().info(
            f"world '{self.world.name}': goal ({goal[0]:.2f}, {goal[1]:.2f}), robot radius "
            f'{self.world.robot_radius_m:g} m, sensor {self.world.sensor.range_m:g} m, '
            f'{value["attempts"]} attempts{", lockstep" if self.lockstep else ""}')
        if self.navigator.goal is None:
            self.get_logger().error(self.navigator.message)

    # --- inputs -------------------------------------------------------------------------

    def _on_odom(self, msg: Odometry):
        stamp_s = conversions.seconds_from_stamp(msg.header.stamp)
        self._odoms[stamp_s] = conversions.pose_from_odometry(msg)
        while len(self._odoms) > ODOM_KEPT:
            self._odoms.popitem(last=False)
        if self._pending is not None and self._stamp(self._pending[0]) == stamp_s:
            scan, arrival = self._pending
            self._pending = None
            self._process(scan, self._odoms[stamp_s], arrival)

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
        """Process a scan with the odometry of its stamp, or keep it until that arrives."""
        pose = self._odoms.get(self._stamp(msg))
        if pose is not None:
            self._process(msg, pose, arrival)
            return
        if self._pending is not None:
            self.get_logger().warning(
                f'dropping the scan of {self._stamp(self._pending[0]):.3f} s: its odometry '
                'never came and a newer scan did', throttle_duration_sec=5.0)
        self._pending = (msg, arrival)

    def _on_goal(self, msg: PoseStamped):
        goal = conversions.goal_from_pose_stamped(msg)
        if msg.header.frame_id not in ('', ODOM_FRAME):
            step = self.navigator.refuse(self._now_s(), f"goal_pose in frame "
                                         f"'{msg.header.frame_id}' refused: expected "
                                         f"'{ODOM_FRAME}'")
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

    def _on_timer(self):
        now = time.monotonic()
        if self._pending is not None and now - self._pending[1] > ODOM_WAIT_S:
            scan, arrival = self._pending
            self._pending = None
            stamp = self._stamp(scan)
            step = self.navigator.refuse(stamp, f'no odometry stamped {stamp:.3f} s came '
                                         f'within {ODOM_WAIT_S:g} s of its scan: stopping')
            self._publish_step(step, stamp)
            self._publish_command(step.command, arrival)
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
        range_min = msg.range_min if math.isfinite(msg.range_min) and msg.range_min > 0 else 0.0
        step = self.navigator.step(stamp, pose, conversions.declared_scan_angles(msg),
                                   conversions.ranges_from_scan(msg), range_min)
        self._publish_step(step, stamp)
        if (step.attempt_ended and self.navigator.state is PlannerState.GOAL_REACHED
                and self.navigator.more_attempts):
            self._held = (msg, arrival)
            self._start_reset(stamp)
            return
        self._publish_command(step.command, arrival)
        self.scan_timings.append((self.latencies_ms[-1], step.times, bool(step.plans)))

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
                    plan.field.potential, grid.resolution, grid.origin, stamp, ODOM_FRAME))
        if step.segment is not None:
            self.local_path_pub.publish(conversions.path_message(step.segment, stamp,
                                                                 ODOM_FRAME))
        if step.statuses:
            # Path and points first: whoever acts on an attempt-ending status finds them in.
            self.path_pub.publish(conversions.path_message(self.navigator.driven_path, stamp,
                                                           ODOM_FRAME))
            self.points_pub.publish(conversions.pose_array_message(
                self.navigator.projected_points, stamp, ODOM_FRAME))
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
        if stamp >= self._goal_stamp_s:
            # An empty path says: no evolved route for this attempt (the known way then).
            self._begin_attempt(points if len(points) else None)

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
        """Return the simulated time of the last scan used (status stamps follow the scans)."""
        return self.navigator.last_stamp_s if self.navigator.last_stamp_s is not None else 0.0


def main(args=None) -> int:
    """Run the planner node; return 1 when the world or a parameter is invalid."""
    return run(Planner, 'planner', args)


if __name__ == '__main__':
    sys.exit(main())
