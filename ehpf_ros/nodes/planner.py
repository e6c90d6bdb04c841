"""
The ``planner`` node: local harmonic fields on each scan (EHPF's first attempt), then routes.

Subscribes ``odom`` (Odometry in ``odom_frame``, at any rate: the pose at a scan's stamp is
interpolated between the odometry around it, :class:`ehpf_ros.nodes.pose_buffer.PoseBuffer`),
``scan`` (any LaserScan: its own angles and range limits, its sensor where TF or the laser_*
parameters put it on the base; both best effort, reliable in ``lockstep``), ``goal_pose``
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
robot's clock may be simulated or the wall clock, with or without ``/clock``. A scan that came
late (the lidar's own delay, a busy machine) is mapped and planned on at the pose of its stamp,
and its command computed for the robot where the newest odometry puts it by then.

Between attempts (attempt k reached the goal, k < ``attempts``) it calls the reset service
asynchronously and leaves the goal scan unanswered until the response (so a lockstep simulator
holds the world still), then waits at most ``route_timeout_s`` wall seconds for an evolved path
stamped with the instant the goal was reached (the optimiser stamps its answer with the status
it answers, so a route of an earlier run or attempt is never taken for this one), holding the
next scan unanswered in lockstep (answering zero otherwise). While it waits it repeats its
waiting status, after the attempt's path and points, every ``WAITING_REPEAT_S``: an optimiser
that was down at the attempt end still records it. Attempt k + 1 follows that route
if it passes the clearance check on the planner's own map; an empty path (the optimiser found
no route), a refused route or none at all means the known way: the best path that reached the
goal, and what the scans showed free.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.exceptions import InvalidServiceNameException
from rclpy.node import Node
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from ehpf_ros.field.harmonic import solver_notice
from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.attempt_handover import Handover, Phase
from ehpf_ros.nodes.parameters import declare_settings
from ehpf_ros.nodes.planner_parameters import lockstep_mismatch, navigator_config, SETTINGS
from ehpf_ros.nodes.pose_buffer import PoseBuffer
from ehpf_ros.nodes.qos import LATCHED, sensor_stream
from ehpf_ros.nodes.runner import run
from ehpf_ros.nodes.scan_matching import Matched, ScanMatcher
from ehpf_ros.nodes.step_publisher import StepPublisher
from ehpf_ros.nodes.transforms import SensorMount
from ehpf_ros.planning.navigator import Navigator
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.frames import scan_at_base
from ehpf_ros.world.model import load_world, Sensor

ODOM_WAIT_S = 2.0  # [s] wall time a scan waits for odometry at or after its stamp
# Odometry is a sensor stream (best effort matches reliable and best-effort publishers alike),
# deep enough for a fast odometry while a scan is being planned on.
ODOM_DEPTH = 50  # messages
TIMER_PERIOD_S = 0.05  # [s] wall period of the timer that bounds the waits
# [s] wall period at which the waiting status goes out again, with the attempt's path and
# points: an optimiser that was down at the attempt end still records it
WAITING_REPEAT_S = 1.0


def sparse_note(sensor: Sensor, swept: Sensor) -> str:
    """Return what a log line adds where the beams sweep less than the sensor's range."""
    if swept.range_m >= sensor.range_m:
        return ''
    return (f'; its beams, {math.degrees(sensor.increment_rad):.1f} deg apart, are planned on '
            f'out to {swept.range_m:.2f} m only, where the gap between two is the robot\'s '
            'diameter')


class Planner(Node):
    """The planner node; keyword arguments (context, namespace, overrides) go to Node."""

    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        value = declare_settings(self, SETTINGS)
        self.world = load_world(value['world'])
        self.lockstep = value['lockstep']
        self.route_timeout_s = value['route_timeout_s']
        self.handover = Handover(self.route_timeout_s)
        self._waiting = None  # (the waiting step, the wall time [s] it goes out again)
        self.odom_frame = value['odom_frame']
        self.poses = PoseBuffer(value['max_pose_extrapolation_s'])
        self.matcher = ScanMatcher(self.poses, self.odom_frame, value['odom_timeout_s'],
                                   ODOM_WAIT_S)
        self.mount = SensorMount(self, (value['laser_x_m'], value['laser_y_m'],
                                        value['laser_yaw_rad']))
        self.scan_noise_std_m = value['scan_noise_std_m']  # [m] negative: read per scan
        self.navigator = Navigator(RobotModel.of(self.world), navigator_config(value))
        # Numbering only: the attempt it takes over starts as any attempt without a route does.
        self.navigator.attempt = value['first_attempt']
        self.latencies_ms: list[float] = []  # scan arrival -> its cmd_vel, wall [ms]
        # Per scan answered by the navigator: (latency [ms], its StageTimes, planned on it).
        self.scan_timings: list[tuple[float, object, bool]] = []
        self.cmd_count = 0
        self.simulator_lockstep: bool | None = None  # as the simulator says, once it has
        self.lockstep_mismatch = ''  # why the two lockstep settings disagree; '' if they do not

        # Odometry first: the executor then takes the odometry of an instant before its scan.
        # In lockstep reliable too: a lost odometry would have the scan of its instant wait
        # ODOM_WAIT_S of wall time (the next comes only after the answer) and go on with an
        # extrapolated pose, so that the run would depend on the machine.
        self.create_subscription(Odometry, 'odom', self._on_odom,
                                 sensor_stream(ODOM_DEPTH, reliable=self.lockstep))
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
        self.outputs = StepPublisher(self, self.navigator, self.odom_frame)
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
            f'{value["attempts"]} attempts{", lockstep" if self.lockstep else ""}'
            + sparse_note(self.world.sensor, self.navigator.robot.sensor))
        if self.navigator.goal is None:
            self.get_logger().error(self.navigator.message)
        # The field solver is the planner's, but only a node's logger reaches /rosout.
        notice = solver_notice()
        if notice is not None:
            self.get_logger().warning(notice)

    # --- inputs -------------------------------------------------------------------------

    def _on_odom(self, msg: Odometry):
        frame, child = conversions.odometry_frames(msg)
        matched = self.matcher.add_odometry(conversions.seconds_from_stamp(msg.header.stamp),
                                            conversions.pose_from_odometry(msg), frame, child)
        if matched is not None:
            self._answer(matched)

    def _on_scan(self, msg: LaserScan):
        arrival = time.monotonic()
        if self.handover.phase is not Phase.RUNNING:
            if self.lockstep:
                self.handover.held = (msg, arrival)  # answered when the next attempt begins
            else:
                self._publish_command((0.0, 0.0), arrival)
            return
        self._match(msg, arrival)

    def _match(self, msg: LaserScan, arrival: float):
        """Process a scan with the pose of its stamp, or keep it until odometry reaches it."""
        for matched in self.matcher.add_scan(msg, self._stamp(msg), arrival):
            self._answer(matched)

    def _answer(self, matched: Matched):
        """Process a scan with its pose, or refuse it saying why."""
        if matched.pose is not None:
            self._process(matched.scan, matched.pose, matched.arrival)
        else:
            self._refuse(matched.scan, matched.arrival, matched.reason)

    def _refuse(self, msg: LaserScan, arrival: float, reason: str):
        stamp = self._stamp(msg)
        step = self.navigator.refuse(stamp, reason)
        self._publish_command(step.command, arrival)
        self.outputs.publish(step, stamp)

    def _on_goal(self, msg: PoseStamped):
        goal = conversions.goal_from_pose_stamped(msg)
        frame = conversions.frame_of(msg)
        if frame not in ('', self.odom_frame):
            step = self.navigator.refuse(self._now_s(), f"goal_pose in frame '{frame}' refused: "
                                         f"expected '{self.odom_frame}'")
        else:
            step = self.navigator.set_goal(goal, self._now_s())
        self.outputs.publish(step, self._now_s())

    def _on_route(self, msg: Path):
        self.handover.route = (conversions.points_from_path(msg),
                               conversions.seconds_from_stamp(msg.header.stamp))
        self._try_route()

    def _on_proven(self, msg: Path):
        """Keep the optimiser's best proven path: the known way survives a planner restart."""
        if self.navigator.add_proven_path(conversions.points_from_path(msg)):
            self.get_logger().info(f'proven path of {len(msg.poses)} poses from the optimiser')

    def _on_simulator_lockstep(self, msg: Bool):
        """Compare the simulator's lockstep with this planner's; say what a mismatch breaks."""
        self.simulator_lockstep = conversions.flag_from_message(msg)
        self.lockstep_mismatch = lockstep_mismatch(self.simulator_lockstep, self.lockstep)
        if self.lockstep_mismatch:
            self.get_logger().error(self.lockstep_mismatch)

    def _on_timer(self):
        now = time.monotonic()
        # No odometry at or after the scan's instant within the wait: extrapolate, or stop.
        matched = self.matcher.expire(now)
        if matched is not None:
            self._answer(matched)
        expired = self.handover.expired(now)
        if expired is Phase.RESETTING:
            self.get_logger().error(f'no answer from the reset service within '
                                    f'{self.route_timeout_s:g} s: going on without a reset')
            self._after_reset()
        elif expired is Phase.WAITING_FOR_ROUTE:
            self.get_logger().warning(f'no evolved route within {self.route_timeout_s:g} s: '
                                      f'attempt {self.navigator.attempt + 1} explores as '
                                      'attempt 1 did')
            self._begin_attempt(None)
        elif self.handover.phase is Phase.WAITING_FOR_ROUTE and now >= self._waiting[1]:
            step = self._waiting[0]
            self.outputs.publish_statuses(step, self.handover.goal_stamp_s)
            self._waiting = (step, now + WAITING_REPEAT_S)

    # --- one scan -----------------------------------------------------------------------

    def _process(self, msg: LaserScan, pose: np.ndarray, arrival: float):
        stamp = self._stamp(msg)
        if conversions.declared_beam_count(msg) is None:
            self._refuse(msg, arrival, f'scan at {stamp:.3f} s refused: angle_min '
                         f'{msg.angle_min:g}, angle_max {msg.angle_max:g} and angle_increment '
                         f'{msg.angle_increment:g} rad declare no beams for its '
                         f'{len(msg.ranges)} ranges; stopping')
            return
        angles, ranges, sensor, noise = self._scan_at_base(msg)
        swept = None if sensor is None else sensor.swept(self.world.robot_radius_m)
        if swept is not None and swept != self.navigator.robot.sensor:
            self.get_logger().info(f'the scans show a sensor of {sensor.range_m:.3f} m, field of '
                                   f'view {math.degrees(sensor.fov_rad):.1f} deg, '
                                   f'{sensor.beams} beams (world file: '
                                   f'{self.world.sensor.range_m:g} m, '
                                   f'{math.degrees(self.world.sensor.fov_rad):g} deg)'
                                   + sparse_note(sensor, swept))
            self.navigator.robot = dataclasses.replace(self.navigator.robot, sensor=swept)
        step = self.navigator.step(stamp, pose, angles, ranges, now_pose=self._newest_pose(stamp),
                                   noise_std_m=noise)
        if (step.attempt_ended and self.navigator.state is PlannerState.GOAL_REACHED
                and self.navigator.more_attempts):
            self.outputs.publish(step, stamp)
            self._start_reset(msg, arrival, stamp)
            return
        # The command first: the robot should not wait for the pictures (the attempt's path,
        # the local field), whose messages cost milliseconds more than the plan itself.
        self._publish_command(step.command, arrival)
        self.scan_timings.append((self.latencies_ms[-1], step.times, bool(step.plans)))
        self.outputs.publish(step, stamp)

    def _newest_pose(self, stamp: float) -> np.ndarray | None:
        """
        Return the pose of the newest odometry where it is newer than a scan's ``stamp`` [s].

        A scan delivered late (a lidar's own latency, a loaded machine) is answered for the
        robot where the odometry says it is by now; None where no newer odometry came (in
        lockstep the odometry and the scan share their instant).
        """
        poses = self.matcher.poses
        if not poses.newest_s > stamp:
            return None
        return poses.lookup(poses.newest_s).pose

    def _scan_at_base(self, msg: LaserScan):
        """Return a scan's angles, ranges seen from the base, sensor (None: refused), noise [m]."""
        # A scan whose ranges disagree with its declared angles goes to the navigator as it is,
        # which refuses it and says why.
        angles = conversions.scan_angles(msg)
        ranges = conversions.ranges_from_scan(msg)
        if len(angles) != len(ranges) or len(ranges) == 0:
            return angles, ranges, None, 0.0
        mount = self.mount.of(self.matcher.base_frame, conversions.frame_of(msg))
        return scan_at_base(angles, ranges, conversions.scan_range_limits(msg),
                            conversions.scan_increment(msg), mount, self.world.sensor,
                            self.world.robot_radius_m, self.scan_noise_std_m)

    def _publish_command(self, command, arrival: float):
        self.cmd_pub.publish(conversions.twist_message(*command))
        self.cmd_count += 1
        self.latencies_ms.append((time.monotonic() - arrival) * 1e3)

    # --- between attempts ---------------------------------------------------------------

    def _start_reset(self, msg: LaserScan, arrival: float, stamp: float):
        self.handover.start_reset(msg, arrival, stamp, time.monotonic())
        if not self.reset_client.service_is_ready():
            self.get_logger().error(f"reset service '{self.reset_client.srv_name}' is not "
                                    'available: the next attempt starts where the robot is')
            self._after_reset()
            return
        self.reset_client.call_async(Trigger.Request()).add_done_callback(self._on_reset)

    def _on_reset(self, future):
        if self.handover.phase is not Phase.RESETTING:
            return  # timed out before; already going on
        result = future.result()
        if result is None or not result.success:
            self.get_logger().error(f'the reset failed: {getattr(result, "message", "")}')
        else:
            self.get_logger().info(f'reset: {result.message}')
        self._after_reset()

    def _after_reset(self):
        """Answer the goal scan, then wait for the route."""
        held = self.handover.wait_for_route(time.monotonic())
        if held is not None:
            self._publish_command((0.0, 0.0), held[1])
        stamp = self.handover.goal_stamp_s
        step = self.navigator.wait_for_route(stamp)
        self.outputs.publish(step, stamp)
        self._waiting = (step, time.monotonic() + WAITING_REPEAT_S)
        self._try_route()

    def _try_route(self):
        if self.handover.phase is not Phase.WAITING_FOR_ROUTE or self.handover.route is None:
            return
        points, stamp = self.handover.route
        if self.handover.route_answers():
            # An empty path says: no evolved route for this attempt (the known way then).
            self._begin_attempt(points if len(points) else None)
        else:
            self.get_logger().info(
                f'a route stamped {stamp:.3f} s is not the answer to this attempt\'s end at '
                f'{self.handover.goal_stamp_s:.3f} s (an earlier run or attempt): still waiting')

    def _begin_attempt(self, route):
        held = self.handover.begin()
        stamp = self.navigator.last_stamp_s or 0.0
        self.outputs.publish(self.navigator.begin_attempt(route, stamp), stamp)
        if held is not None:
            self._match(*held)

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
