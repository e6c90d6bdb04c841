"""Launch-free tests of the planner node: with the lockstep simulator, and fed bad input."""

import math
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import Log
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32

from ehpf_ros.evaluation.shortest_path import shortest_path
from ehpf_ros.field import harmonic as field
from ehpf_ros.nodes import conversions as conv
from ehpf_ros.nodes.planner import LATCHED, ODOM_WAIT_S, Phase, Planner
from ehpf_ros.nodes.simulator import Simulator
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.sim.physics import beam_angles, beam_increment, cast_rays, WallGeometry
from ehpf_ros.world.frames import compose
from ehpf_ros.world.model import load_world

pytestmark = pytest.mark.ros

WAIT_S = 60.0  # [s] wall bound of a whole attempt in lockstep
REPLY_S = 10.0  # [s] wall bound of one answer
TWO_WALLS_SHORTEST_M = 12.12  # [m] shortest_path(two_walls), checked below


class Watcher(Node):
    """Hears the planner (and the simulator's collision count); can play scan, odom, goal."""

    def __init__(self, context, namespace):
        super().__init__('watcher', context=context, namespace=namespace)
        self.statuses, self.twists, self.fields, self.paths, self.points = [], [], [], [], []
        self.local_paths, self.collisions = [], []
        self.create_subscription(DiagnosticArray, 'ehpf/status', self._on_status, 50)
        self.create_subscription(Twist, 'cmd_vel', self.twists.append, 50)
        self.create_subscription(OccupancyGrid, 'ehpf/local_field', self.fields.append, 50)
        self.create_subscription(Path, 'ehpf/path', self.paths.append, 50)
        self.create_subscription(Path, 'ehpf/local_path', self.local_paths.append, 50)
        self.create_subscription(PoseArray, 'ehpf/projected_points', self.points.append, 50)
        self.create_subscription(UInt32, 'collisions', self.collisions.append, LATCHED)
        self.scan_pub = self.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)
        self.odom_pub = self.create_publisher(Odometry, 'odom', 10)
        self.goal_pub = self.create_publisher(PoseStamped, 'goal_pose', 10)
        self.route_pub = self.create_publisher(Path, 'ehpf/evolved_path', LATCHED)

    def _on_status(self, msg):
        self.statuses.append(conv.status_from_message(msg))

    def states(self):
        """Return the states reported, in order."""
        return [s.state for s in self.statuses]


@pytest.fixture
def rig(ros_context, ros_namespace):
    """Build a planner (and optionally a lockstep simulator) with a watcher on one executor."""
    nodes = []
    executor = SingleThreadedExecutor(context=ros_context)

    def build(simulator=True, simulator_lockstep=True, **overrides):
        watcher = Watcher(ros_context, ros_namespace)
        made = [watcher]
        # With the simulator, the planner takes its ground truth (the world file's frame, where
        # a reset puts the robot back at the start), as the experiment and the launch file do.
        in_map = {}
        if simulator:
            in_map = {'cli_args': ['--ros-args', '-r', 'odom:=ground_truth/odom']}
            overrides.setdefault('odom_frame', 'map')
        planner = Planner(context=ros_context, namespace=ros_namespace, **in_map,
                          parameter_overrides=[Parameter(k, value=v)
                                               for k, v in overrides.items()])
        made.append(planner)
        if simulator:
            same_world = [Parameter('world', value=overrides['world'])] \
                if 'world' in overrides else []
            sim = Simulator(context=ros_context, namespace=ros_namespace,
                            parameter_overrides=[Parameter('lockstep',
                                                           value=simulator_lockstep),
                                                 Parameter('real_time_factor', value=1000.0),
                                                 Parameter('lockstep_timeout_s', value=30.0),
                                                 *same_world])
            made.append(sim)
        for node in made:
            nodes.append(node)
            executor.add_node(node)
        planner.simulator = sim if simulator else None
        return planner, watcher, executor

    yield build
    executor.shutdown()
    for node in nodes:
        node.destroy_node()


def test_first_attempt_reaches_the_two_walls_goal_without_collision(rig, spin_until):
    """Lockstep, one attempt: the goal, no contact, <= 1.35 x the shortest path, the figures."""
    planner, watcher, executor = rig(lockstep=True, attempts=1)
    world = planner.world
    assert shortest_path(world).length_m == pytest.approx(TWO_WALLS_SHORTEST_M, abs=0.01)
    assert spin_until(executor, lambda: PlannerState.FINISHED in watcher.states(), WAIT_S)
    spin_until(executor, lambda: False, 0.3)
    reached = [s for s in watcher.statuses if s.state is PlannerState.GOAL_REACHED]
    assert len(reached) == 1
    end = reached[0]
    assert end.stamp_s < 120.0  # simulated seconds
    assert watcher.collisions and watcher.collisions[-1].data == 0
    path = conv.points_from_path([p for p in watcher.paths
                                  if conv.seconds_from_stamp(p.header.stamp) == end.stamp_s][-1])
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert np.linalg.norm(path[-1] - world.goal) <= 0.1
    assert length == pytest.approx(end.path_length_m, rel=1e-9)
    assert length <= 1.35 * TWO_WALLS_SHORTEST_M  # 1.214 (as test_navigator's physics run)
    # One local field published per field solved, and every q_p published at the end: one per
    # field but those of plans on the receding horizon that kept the segment (a few).
    assert len(watcher.fields) == end.local_fields
    points = [p for p in watcher.points if conv.seconds_from_stamp(p.header.stamp) == end.stamp_s]
    published = conv.points_from_pose_array(points[-1])
    assert published == pytest.approx(planner.navigator.projected_points)
    assert 0.8 * end.local_fields <= len(published) <= end.local_fields
    # Exactly one cmd_vel per scan the simulator published (its lockstep depends on it): the
    # last scan may still be on its way.
    assert planner.simulator.scans_published - planner.cmd_count in (0, 1)
    before = planner.navigator.explorer.fields_before_goal_in_view
    print(f'\ntwo_walls attempt 1 through the nodes: {length:.2f} m '
          f'({length / TWO_WALLS_SHORTEST_M:.3f} x shortest), {end.local_fields} local fields, '
          f'{before} before the goal came into view (paper: 6), sim {end.stamp_s:.1f} s, '
          f'median scan -> cmd_vel {np.median(planner.latencies_ms):.1f} ms')
    assert before is not None and 1 <= before < end.local_fields


def test_a_boxed_goal_ends_unreachable_and_the_robot_stands(rig, spin_until, tmp_path):
    """Four walls round the goal: UNREACHABLE (enclosed) with its stamp, then zero twists."""
    world = {'name': 'boxed', 'bounds': [0.0, 0.0, 5.0, 5.0], 'wall_thickness': 0.1,
             'walls': [[2.4, 2.4, 3.6, 2.4], [3.6, 2.4, 3.6, 3.6], [3.6, 3.6, 2.4, 3.6],
                       [2.4, 3.6, 2.4, 2.4]],
             'robot': {'radius': 0.2}, 'start': [1.0, 1.0, 45.0], 'goal': [3.0, 3.0],
             'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360}}
    path = tmp_path / 'boxed.yaml'
    path.write_text(yaml.safe_dump(world))
    planner, watcher, executor = rig(lockstep=True, attempts=1, world=str(path))
    assert spin_until(executor, lambda: PlannerState.UNREACHABLE in watcher.states(), WAIT_S)
    end = [s for s in watcher.statuses if s.state is PlannerState.UNREACHABLE][0]
    assert 'enclosed by sensed walls' in end.message and end.stamp_s < 45.0
    heard = len(watcher.twists)
    spin_until(executor, lambda: len(watcher.twists) >= heard + 5, REPLY_S)
    later = watcher.twists[heard:]
    assert len(later) >= 5
    assert all(t.linear.x == 0.0 and t.angular.z == 0.0 for t in later)
    assert watcher.collisions[-1].data == 0


def test_second_attempt_follows_a_published_route(rig, spin_until):
    """After the goal: reset, wait for the route, follow it (near its length), FINISHED."""
    planner, watcher, executor = rig(lockstep=True, attempts=2, route_timeout_s=30.0)
    world = planner.world
    route = shortest_path(world, extra_clearance_m=0.1).path
    assert spin_until(executor, lambda: PlannerState.WAITING_FOR_ROUTE in watcher.states(),
                      WAIT_S)
    first_end = [s for s in watcher.statuses if s.state is PlannerState.GOAL_REACHED][0]
    # While it waits, the waiting status comes again (for an optimiser that missed the end),
    # stamped with the goal's instant.
    assert spin_until(executor, lambda: sum(
        s.state is PlannerState.WAITING_FOR_ROUTE for s in watcher.statuses) >= 2, WAIT_S)
    assert {s.stamp_s for s in watcher.statuses
            if s.state is PlannerState.WAITING_FOR_ROUTE} == {first_end.stamp_s}
    # A route answering another attempt end (an earlier run's, remembered) is not this one's.
    watcher.route_pub.publish(conv.path_message(route[::-1], first_end.stamp_s + 50.0))
    spin_until(executor, lambda: False, 1.0)
    assert planner.handover.phase is Phase.WAITING_FOR_ROUTE
    watcher.route_pub.publish(conv.path_message(route, first_end.stamp_s))
    assert spin_until(executor, lambda: PlannerState.FINISHED in watcher.states(), WAIT_S)
    spin_until(executor, lambda: False, 0.3)
    ends = [s for s in watcher.statuses if s.state is PlannerState.GOAL_REACHED]
    assert [s.attempt for s in ends] == [1, 2]
    assert watcher.collisions[-1].data == 0
    route_length = float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
    print(f'\nattempt 2 given a {route_length:.2f} m route: {ends[1].route_kind}, '
          f'{ends[1].path_length_m:.2f} m, {ends[1].local_fields} local fields')
    # The route crosses space attempt 1 may not have seen: a bet, followed where it is worth
    # its price against the known way (route_following), else the known way, no longer than
    # attempt 1 and then pulled tight.
    assert ends[1].local_fields == 0 and ends[1].route_kind in ('bet', 'proven')
    taken = route_length if ends[1].route_kind == 'bet' else ends[0].path_length_m
    assert ends[1].path_length_m <= 1.1 * taken
    assert ends[1].path_length_m < ends[0].path_length_m


def bad_input_rig(rig, spin_until):
    """Return a planner without simulator and a function that plays one scan, odom pair."""
    planner, watcher, executor = rig(simulator=False)
    world = planner.world
    assert spin_until(executor, lambda: watcher.scan_pub.get_subscription_count() > 0, REPLY_S)
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    angles = beam_angles(world.sensor)

    def play(stamp_s, ranges=None, pose=None, odom=True, declared=None):
        pose = np.array(world.start if pose is None else pose, dtype=float)
        if ranges is None:
            ranges = cast_rays(pose[:2], angles + pose[2], walls, world.sensor.range_m)
        msg = conv.laser_scan_message(np.asarray(ranges), stamp_s, 'base_scan',
                                      float(angles[0]), beam_increment(world.sensor), 0.02,
                                      world.sensor.range_m)
        if declared is not None:
            msg.angle_max = float(angles[0] + (declared - 1) * beam_increment(world.sensor))
        if odom:
            watcher.odom_pub.publish(conv.odometry_message(pose, np.zeros(3), stamp_s))
        count = len(watcher.twists)
        watcher.scan_pub.publish(msg)
        assert spin_until(executor, lambda: len(watcher.twists) > count, REPLY_S)
        return watcher.twists[-1]

    return planner, watcher, executor, play


def assert_refused(watcher, twist, state, words):
    """Check that the last answer is a zero twist and the last status says why."""
    assert (twist.linear.x, twist.angular.z) == (0.0, 0.0)
    status = watcher.statuses[-1]
    assert status.state is state
    for word in words:
        assert word in status.message


def test_bad_scans_and_odometry_stop_the_robot_and_say_why(rig, spin_until):
    """Empty, all-inf, all-NaN, short, older, NaN odometry: zero twist and INVALID_INPUT."""
    planner, watcher, executor, play = bad_input_rig(rig, spin_until)
    beams = planner.world.sensor.beams
    good = play(1.0)
    assert good.linear.x != 0.0 or good.angular.z != 0.0  # a healthy scan drives
    invalid = PlannerState.INVALID_INPUT
    assert_refused(watcher, play(1.1, ranges=np.zeros(0), declared=beams), invalid,
                   ['refused', '0 ranges for 360'])
    assert_refused(watcher, play(1.2, ranges=np.full(beams, math.inf)), invalid,
                   ['no beam returned', 'known wall'])
    assert_refused(watcher, play(1.3, ranges=np.full(beams, math.nan)), invalid,
                   ['all NaN'])
    assert_refused(watcher, play(1.4, ranges=np.ones(beams - 10), declared=beams), invalid,
                   ['350 ranges for 360'])
    assert_refused(watcher, play(0.5), invalid, ['not newer'])
    assert_refused(watcher, play(1.5, pose=[math.nan, 7.9, 0.7]), invalid, ['not a finite'])
    assert spin_until(executor, lambda: False, 0.2) is False
    resumed = play(1.6)
    assert resumed.linear.x != 0.0 or resumed.angular.z != 0.0
    assert watcher.statuses[-1].state is PlannerState.DRIVING


@pytest.mark.parametrize('lockstep', [True, False])
def test_in_lockstep_the_scans_and_the_odometry_are_taken_reliably(rig, lockstep):
    """In lockstep neither may be lost: the scan would wait ODOM_WAIT_S of wall time."""
    planner, _, _ = rig(simulator=False, lockstep=lockstep)
    wanted = ReliabilityPolicy.RELIABLE if lockstep else ReliabilityPolicy.BEST_EFFORT
    taken = {sub.topic_name.rsplit('/', 1)[-1]: sub.qos_profile.reliability
             for sub in planner.subscriptions}
    assert (taken['odom'], taken['scan']) == (wanted, wanted)


def test_a_scan_without_its_odometry_is_answered_with_zero(rig, spin_until):
    """No odometry of the scan's stamp: after a bounded wait, zero twist and the reason."""
    _, watcher, _, play = bad_input_rig(rig, spin_until)
    assert_refused(watcher, play(2.0, odom=False), PlannerState.INVALID_INPUT,
                   ['no odometry for the stamp 2.000 s', 'no odometry yet'])


def test_bad_goals_are_refused_and_the_robot_stops(rig, spin_until):
    """A goal outside the bounds or inside the outer wall: INVALID_INPUT, zero twists."""
    _, watcher, executor, play = bad_input_rig(rig, spin_until)
    play(1.0)
    for goal, words in (((12.0, 3.0), ['outside the bounds']),
                        ((9.98, 7.9), ['inside the outer wall'])):
        count = len(watcher.statuses)
        watcher.goal_pub.publish(conv.pose_stamped_message(goal, 1.0))
        assert spin_until(executor, lambda: len(watcher.statuses) > count, REPLY_S)
        assert watcher.statuses[-1].state is PlannerState.INVALID_INPUT
        assert all(w in watcher.statuses[-1].message for w in words)
        assert_refused(watcher, play(1.1 + 0.1 * count), PlannerState.INVALID_INPUT,
                       ['goal refused'])
    watcher.goal_pub.publish(conv.pose_stamped_message((7.5, 7.0), 2.0))
    assert spin_until(executor, lambda: 'new goal' in watcher.statuses[-1].message, REPLY_S)
    twist = play(3.0)
    assert twist.linear.x != 0.0 or twist.angular.z != 0.0


# --- odometry of other instants, frames, the sensor's mount -----------------------------------

def scan_message(world, pose, stamp_s, mount=(0.0, 0.0, 0.0), range_m=None, frame='base_scan'):
    """Return the LaserScan a laser at ``mount`` on the base at ``pose`` takes at ``stamp_s``."""
    range_m = world.sensor.range_m if range_m is None else range_m
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    laser = compose(pose, mount)
    angles = beam_angles(world.sensor)  # in the laser's own frame
    ranges = cast_rays(laser[:2], angles + laser[2], walls, range_m)
    return conv.laser_scan_message(ranges, stamp_s, frame, float(angles[0]),
                                   beam_increment(world.sensor), 0.02, range_m)


def odometry(pose, stamp_s, frame='odom'):
    """Return the Odometry of a pose at rest."""
    return conv.odometry_message(np.asarray(pose, float), np.zeros(3), stamp_s, frame,
                                 'base_footprint')


def answer(watcher, executor, spin_until, publish):
    """Publish (a callable), then return the next cmd_vel, or None after REPLY_S."""
    count = len(watcher.twists)
    publish()
    if not spin_until(executor, lambda: len(watcher.twists) > count, REPLY_S):
        return None
    return watcher.twists[count]


def test_the_scan_pose_is_interpolated_between_odometry_of_other_instants(rig, spin_until):
    """Odometry 20 ms apart around the scan: the pose used is the blend, not either one."""
    planner, watcher, executor, _ = bad_input_rig(rig, spin_until)
    world = planner.world
    before = np.array(world.start) + (-0.05, 0.0, 0.0)
    after = np.array(world.start) + (0.05, 0.0, 0.0)
    watcher.odom_pub.publish(odometry(before, 0.99))
    watcher.odom_pub.publish(odometry(after, 1.01))
    spin_until(executor, lambda: len(planner.poses) == 2, REPLY_S)
    twist = answer(watcher, executor, spin_until,
                   lambda: watcher.scan_pub.publish(scan_message(world, world.start, 1.0)))
    assert twist is not None and (twist.linear.x != 0.0 or twist.angular.z != 0.0)
    status = watcher.statuses[-1]
    assert status.state is not PlannerState.INVALID_INPUT
    expected = float(np.linalg.norm(np.array(world.goal) - np.array(world.start[:2])))
    assert status.distance_to_goal_m == pytest.approx(expected, abs=1e-6)


def test_a_scan_ahead_of_the_odometry_waits_for_it(rig, spin_until):
    """The scan comes first; the next odometry past its stamp lets it be answered at once."""
    planner, watcher, executor, _ = bad_input_rig(rig, spin_until)
    world = planner.world
    watcher.odom_pub.publish(odometry(world.start, 0.98))
    spin_until(executor, lambda: len(planner.poses) == 1, REPLY_S)
    count = len(watcher.twists)
    watcher.scan_pub.publish(scan_message(world, world.start, 1.0))
    spin_until(executor, lambda: planner.matcher.pending is not None, REPLY_S)
    assert len(watcher.twists) == count  # held: no odometry at or after 1.0 s yet
    waited_from = time.monotonic()
    twist = answer(watcher, executor, spin_until,
                   lambda: watcher.odom_pub.publish(odometry(world.start, 1.02)))
    assert twist is not None and (twist.linear.x != 0.0 or twist.angular.z != 0.0)
    assert time.monotonic() - waited_from < ODOM_WAIT_S  # not the bounded wait running out
    assert watcher.statuses[-1].state is not PlannerState.INVALID_INPUT


def test_without_newer_odometry_the_pose_is_extrapolated_a_little_only(rig, spin_until):
    """After the bounded wait: 30 ms past the odometry drives on, 300 ms past it stops."""
    planner, watcher, executor, _ = bad_input_rig(rig, spin_until)
    world = planner.world
    start = np.array(world.start)
    for k, stamp in enumerate((0.96, 0.98, 1.0)):
        watcher.odom_pub.publish(odometry(start + (0.01 * k, 0.0, 0.0), stamp))
    spin_until(executor, lambda: len(planner.poses) == 3, REPLY_S)
    twist = answer(watcher, executor, spin_until,
                   lambda: watcher.scan_pub.publish(scan_message(world, start, 1.03)))
    assert twist is not None and (twist.linear.x != 0.0 or twist.angular.z != 0.0)
    moved = start[:2] + (0.035, 0.0)  # 0.5 m/s for 70 ms from the first odometry
    assert watcher.statuses[-1].distance_to_goal_m == pytest.approx(
        float(np.linalg.norm(np.array(world.goal) - moved)), abs=1e-6)
    refused = answer(watcher, executor, spin_until,
                     lambda: watcher.scan_pub.publish(scan_message(world, start, 1.3)))
    assert_refused(watcher, refused, PlannerState.INVALID_INPUT,
                   ['no odometry for the stamp 1.300 s', 'more than the extrapolation allowed'])


def test_stale_odometry_stops_the_robot_at_once(rig, spin_until):
    """A scan stamped beyond odom_timeout_s after the newest odometry: zero twist, say so."""
    planner, watcher, executor, _ = bad_input_rig(rig, spin_until)
    world = planner.world
    watcher.odom_pub.publish(odometry(world.start, 1.0))
    spin_until(executor, lambda: len(planner.poses) == 1, REPLY_S)
    waited_from = time.monotonic()
    twist = answer(watcher, executor, spin_until,
                   lambda: watcher.scan_pub.publish(scan_message(world, world.start, 2.0)))
    assert time.monotonic() - waited_from < ODOM_WAIT_S  # refused on arrival, no wait
    assert_refused(watcher, twist, PlannerState.INVALID_INPUT,
                   ['odometry is stale', '1.000 s older', 'odom_timeout_s 0.5'])


def test_odometry_in_another_frame_is_refused_with_the_reason(rig, spin_until):
    """Odometry in 'map' for a planner in 'odom': not used, and the scan says why."""
    planner, watcher, executor, _ = bad_input_rig(rig, spin_until)
    world = planner.world
    watcher.odom_pub.publish(odometry(world.start, 1.0, frame='map'))
    twist = answer(watcher, executor, spin_until,
                   lambda: watcher.scan_pub.publish(scan_message(world, world.start, 1.0)))
    assert_refused(watcher, twist, PlannerState.INVALID_INPUT,
                   ["in frame 'map' ignored", "expected 'odom'"])
    assert len(planner.poses) == 0


def first_projected_point(ros_context, namespace, spin_until, world, pose, scan, **overrides):
    """Build a planner, give it one odometry and one scan, return its first q_p (x, y)."""
    executor = SingleThreadedExecutor(context=ros_context)
    watcher = Watcher(ros_context, namespace)
    planner = Planner(context=ros_context, namespace=namespace,
                      parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    try:
        for node in (watcher, planner):
            executor.add_node(node)
        assert spin_until(executor, lambda: watcher.scan_pub.get_subscription_count() > 0,
                          REPLY_S)
        watcher.odom_pub.publish(odometry(pose, 1.0))
        spin_until(executor, lambda: len(planner.poses) == 1, REPLY_S)
        watcher.scan_pub.publish(scan)
        assert spin_until(executor, lambda: len(watcher.points) > 0, REPLY_S)
        points = conv.points_from_pose_array(watcher.points[-1])
        return points[-1], planner.navigator.robot.sensor
    finally:
        executor.shutdown()
        planner.destroy_node()
        watcher.destroy_node()


def test_a_laser_mounted_backwards_and_off_centre_plans_as_one_at_the_centre(
        ros_context, ros_namespace, spin_until):
    """The same q_p with the mount given; a different one when the mount is not given."""
    world = load_world('two_walls')
    mount = (0.05, -0.03, math.pi)
    centred, _ = first_projected_point(ros_context, ros_namespace + '_a', spin_until, world,
                                       world.start, scan_message(world, world.start, 1.0))
    mounted, sensor = first_projected_point(
        ros_context, ros_namespace + '_b', spin_until, world, world.start,
        scan_message(world, world.start, 1.0, mount, frame='laser'),
        laser_x_m=mount[0], laser_y_m=mount[1], laser_yaw_rad=mount[2])
    unknown, _ = first_projected_point(
        ros_context, ros_namespace + '_c', spin_until, world, world.start,
        scan_message(world, world.start, 1.0, mount, frame='laser'))
    print(f'\nq_p: centred {centred}, mounted {mounted}, mount not given {unknown}')
    assert np.linalg.norm(mounted - centred) < 0.15  # the range less the 6 cm offset
    assert np.linalg.norm(unknown - centred) > 0.5  # the world seen turned round
    assert sensor.range_m == pytest.approx(world.sensor.range_m - math.hypot(0.05, 0.03))


def test_a_shorter_scan_range_than_the_world_files_is_planned_with(
        ros_context, ros_namespace, spin_until):
    """A 1 m laser in a 1.5 m world: the planner takes 1 m, and q_p lies within it."""
    world = load_world('two_walls')
    point, sensor = first_projected_point(
        ros_context, ros_namespace, spin_until, world, world.start,
        scan_message(world, world.start, 1.0, range_m=1.0))
    assert sensor.range_m == pytest.approx(1.0) and sensor.full_circle
    assert np.linalg.norm(point - np.array(world.start[:2])) < 1.0


def test_before_any_scan_the_node_clock_stamps_the_status(ros_context, ros_namespace,
                                                          spin_until):
    """use_sim_time: a goal refused before the first scan is stamped with /clock's time."""
    executor = SingleThreadedExecutor(context=ros_context)
    watcher = Watcher(ros_context, ros_namespace)
    clock_pub = watcher.create_publisher(Clock, 'clock', 10)
    planner = Planner(context=ros_context, namespace=ros_namespace,
                      cli_args=['--ros-args', '-r', f'/clock:={ros_namespace}/clock'],
                      parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        for node in (watcher, planner):
            executor.add_node(node)
        assert spin_until(executor, lambda: clock_pub.get_subscription_count() > 0, REPLY_S)
        clock_pub.publish(conv.clock_message(123.4))
        assert spin_until(executor,
                          lambda: planner.get_clock().now().nanoseconds == 123_400_000_000,
                          REPLY_S)
        watcher.goal_pub.publish(conv.pose_stamped_message((12.0, 3.0), 0.0))
        assert spin_until(executor, lambda: watcher.statuses, REPLY_S)
        status = watcher.statuses[-1]
        assert status.state is PlannerState.INVALID_INPUT
        assert 'outside the bounds' in status.message
        assert status.stamp_s == pytest.approx(123.4)
    finally:
        executor.shutdown()
        planner.destroy_node()
        watcher.destroy_node()


def rosout_listener(context, namespace, executor):
    """Return a node on the executor and the /rosout messages it receives (past ones too)."""
    logs = []
    listener = Node('log_listener', context=context, namespace=namespace)
    # /rosout is transient local: what was said before this subscription still comes.
    listener.create_subscription(Log, '/rosout', logs.append, QoSProfile(
        depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    executor.add_node(listener)
    return listener, logs


def test_a_missing_fast_field_solver_is_said_on_rosout(rig, spin_until, monkeypatch,
                                                       ros_context, ros_namespace):
    """Without qdldl the planner's own logger says that fields are solved with SuperLU."""
    monkeypatch.setattr(field, 'qdldl', None)
    planner, _, executor = rig(simulator=False)
    listener, logs = rosout_listener(ros_context, ros_namespace, executor)
    try:
        def said():
            return [m for m in logs
                    if m.name == planner.get_logger().name and 'SuperLU' in m.msg]
        assert spin_until(executor, said, REPLY_S)
        assert said()[0].level == Log.WARN and 'qdldl' in said()[0].msg
    finally:
        executor.remove_node(listener)
        listener.destroy_node()


@pytest.mark.parametrize('lockstep, reliability', [
    (True, ReliabilityPolicy.RELIABLE), (False, ReliabilityPolicy.BEST_EFFORT)])
def test_in_lockstep_the_scans_are_taken_reliably(rig, lockstep, reliability):
    """In lockstep no scan may be lost (the simulator waits for its answer); else best effort."""
    planner, _, _ = rig(simulator=False, lockstep=lockstep)
    subscribed = [info for info in planner.get_subscriptions_info_by_topic(
        planner.resolve_topic_name('scan')) if info.node_name == 'planner']
    assert [info.qos_profile.reliability for info in subscribed] == [reliability]


@pytest.mark.parametrize('planner_lockstep, simulator_lockstep', [
    (False, True), (True, False), (True, True)])
def test_a_lockstep_setting_other_than_the_simulators_is_reported(
        rig, spin_until, ros_context, ros_namespace, planner_lockstep, simulator_lockstep):
    """The simulator's latched lockstep is compared: a mismatch is an error on /rosout."""
    planner, _, executor = rig(lockstep=planner_lockstep, simulator_lockstep=simulator_lockstep)
    listener, logs = rosout_listener(ros_context, ros_namespace, executor)
    try:
        assert spin_until(executor, lambda: planner.simulator_lockstep is not None, REPLY_S)
        assert planner.simulator_lockstep is simulator_lockstep
        if planner_lockstep == simulator_lockstep:
            assert planner.lockstep_mismatch == ''
            return
        mismatch = planner.lockstep_mismatch
        assert (f'simulator runs with lockstep {simulator_lockstep} but this planner with '
                f'lockstep {planner_lockstep}') in mismatch
        assert 'set the same lockstep on both' in mismatch
        assert spin_until(executor, lambda: [m for m in logs if m.msg == mismatch], REPLY_S)
        assert [m.level for m in logs if m.msg == mismatch] == [Log.ERROR]
    finally:
        executor.remove_node(listener)
        listener.destroy_node()
