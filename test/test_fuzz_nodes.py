"""
Fuzzing the real nodes: bad parameters are refused clearly, bad messages never kill the planner.

(a) Every declared parameter of the planner, the optimiser and the simulator, set out of its
range and to the wrong type, at construction (``parameter_overrides``: the constructor either
builds the node or raises one of :data:`ehpf_ros.nodes.runner.STARTUP_ERRORS`, which ``main``
turns into a fatal log line and exit code 1) and at run time (``set_parameters``: an
unsuccessful result with a reason, the value unchanged, the node still working).
(b) The planner fed LaserScan, Odometry, goal PoseStamped and Path messages with NaN, inf,
mismatched lengths and huge sizes over DDS answers every scan with a finite Twist.

Hypothesis profiles, chosen by ``EHPF_HYPOTHESIS_PROFILE`` and registered in ``conftest.py``
(``ci``, the default, derandomised, and ``long``); the examples of these tests are a
tenth of the profile's (they start nodes and wait for DDS), every wait is bounded.
"""

import math
import tempfile
from pathlib import Path as FilePath

import numpy as np
import pytest
from conftest import costly_examples
from geometry_msgs.msg import PoseStamped, Twist
from hypothesis import example, given, settings, strategies as st
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from ehpf_ros.nodes import conversions as conv, optimiser, planner, simulator
from ehpf_ros.nodes.planner import LATCHED, Planner
from ehpf_ros.nodes.runner import STARTUP_ERRORS
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.sim.physics import beam_angles, beam_increment, cast_rays, WallGeometry
from ehpf_ros.world.model import load_world

ROS_EXAMPLES = costly_examples(10, 5)

pytestmark = pytest.mark.ros

REPLY_S = 10.0  # [s] wall bound of one answer
# [s] the same after a Path of 100 000 poses, which the planner reads and checks before it
# answers the next scan (15 to 20 s on a loaded 2-core machine)
HUGE_REPLY_S = 120.0
NODES = {'planner': (planner.Planner, planner.SETTINGS),
         'optimiser': (optimiser.Optimiser, optimiser.SETTINGS),
         'simulator': (simulator.Simulator, simulator.SETTINGS)}
WRONG_TYPE = {bool: [1, 'true', 0.5], int: [1.5, 'seven', True, [1, 2]],
              float: ['0.5', True, [0.5, 1.0]], str: [3, 2.5, False, ['a']]}
STRINGS = ['', ' ', 'no_such_world', '../../no/such/file.yaml', 'a b', '/', '~', '1bad',
           'x' * 2000, 'two_walls/../house', '%s%n', 'ünïcode']


def out_of_range(setting) -> list:
    """Return values beyond a setting's declared range (and NaN, inf for a float)."""
    if isinstance(setting.default, bool) or setting.low is None:
        return []
    if isinstance(setting.default, int):
        return [int(setting.low) - 1, int(setting.high) + 1, 2 ** 63 - 1, -(2 ** 63)]
    span = setting.high - setting.low
    return [setting.low - max(1e-6, 1e-3 * span), setting.high + max(1e-6, 1e-3 * span),
            math.nan, math.inf, -math.inf]


def bad_values(name, setting) -> list:
    """Return every wrong-typed and out-of-range value tried for a parameter."""
    values = WRONG_TYPE[type(setting.default)] + out_of_range(setting)
    if isinstance(setting.default, str):
        values = values + STRINGS
    return values


def base_overrides(node_name, folder) -> list:
    """Return the overrides every fuzzed node starts from (its files kept in ``folder``)."""
    if node_name == 'optimiser':
        return [Parameter('memory_file', value=str(FilePath(folder) / 'memory.yaml'))]
    return []


def construct(ros_context, ros_namespace, node_name, name, value, folder):
    """Build a node with one parameter overridden; return None or the startup error raised."""
    node_class, _ = NODES[node_name]
    overrides = [p for p in base_overrides(node_name, folder) if p.name != name]
    if node_name == 'optimiser' and name == 'memory_file' and isinstance(value, str):
        value = str(FilePath(folder) / value.lstrip('/~'))  # never outside the test's folder
    try:
        node = node_class(context=ros_context, namespace=ros_namespace,
                          parameter_overrides=overrides + [Parameter(name, value=value)])
    except STARTUP_ERRORS as error:
        return error
    node.destroy_node()
    return None


@pytest.mark.parametrize('node_name', sorted(NODES))
def test_every_parameter_out_of_range_or_mistyped_is_refused_at_start(
        node_name, ros_context, ros_namespace):
    """Each bad override: a startup error naming the parameter, or a node that starts."""
    _, table = NODES[node_name]
    wrong = []
    with tempfile.TemporaryDirectory() as folder:
        for name, setting in table.items():
            for value in bad_values(name, setting):
                try:
                    error = construct(ros_context, ros_namespace, node_name, name, value,
                                      folder)
                except Exception as other:  # anything else would kill main() with a traceback
                    wrong.append(f'{name}={value!r}: {type(other).__name__}: {other}')
                    continue
                must_refuse = not isinstance(value, type(setting.default)) or \
                    isinstance(value, bool) != isinstance(setting.default, bool) or \
                    value in out_of_range(setting) or (isinstance(value, float)
                                                       and math.isnan(value))
                if must_refuse and error is None:
                    wrong.append(f'{name}={value!r}: accepted')
                elif error is not None and name not in str(error) \
                        and not isinstance(setting.default, str):
                    wrong.append(f'{name}={value!r}: error does not name it: {error}')
    assert not wrong, '\n'.join(wrong)


def test_the_start_check_can_fail(ros_context, ros_namespace):
    """A good override starts the node; a bad one is a startup error naming the parameter."""
    with tempfile.TemporaryDirectory() as folder:
        assert construct(ros_context, ros_namespace, 'planner', 'attempts', 2, folder) is None
        error = construct(ros_context, ros_namespace, 'planner', 'attempts', 'two', folder)
    assert isinstance(error, ValueError) and 'attempts' in str(error)


@pytest.mark.parametrize('node_name', sorted(NODES))
def test_bad_parameters_at_run_time_are_refused_with_a_reason(
        node_name, ros_context, ros_namespace, spin_until):
    """set_parameters with a bad value: unsuccessful, a reason, the value kept; node alive."""
    node_class, table = NODES[node_name]
    with tempfile.TemporaryDirectory() as folder:
        node = node_class(context=ros_context, namespace=ros_namespace,
                          parameter_overrides=base_overrides(node_name, folder))
        try:
            wrong = []
            for name, setting in table.items():
                for value in bad_values(name, setting):
                    before = node.get_parameter(name).value
                    result = node.set_parameters([Parameter(name, value=value)])[0]
                    if result.successful or not result.reason:
                        wrong.append(f'{name}={value!r}: {result}')
                    if node.get_parameter(name).value != before:
                        wrong.append(f'{name}={value!r}: changed to '
                                     f'{node.get_parameter(name).value!r}')
            assert not wrong, '\n'.join(wrong)
            live = {n: s for n, s in table.items() if s.live}
            if live:
                run_time_fuzz_of_live_parameters(node, live, ros_context, spin_until)
        finally:
            node.destroy_node()


def scans_taken(node) -> int:
    """Return the scans a simulator has taken: published, or lost on purpose (its faults)."""
    return node.scans_published + node.scan_loss.lost


def run_time_fuzz_of_live_parameters(node, live, ros_context, spin_until):
    """Set live parameters to drawn values; the good ones are taken and the node runs on."""
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    values = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                       st.integers(-10, 10 ** 4), st.booleans(), st.text(max_size=3))

    @settings(max_examples=ROS_EXAMPLES)
    @given(name=st.sampled_from(sorted(live)), value=values)
    @example(name='real_time_factor', value=math.nan)
    @example(name='real_time_factor', value=1000.0)
    def check(name, value):
        setting = live[name]
        before = node.get_parameter(name).value
        result = node.set_parameters([Parameter(name, value=value)])[0]
        fits = type(value) is type(setting.default) and (
            setting.low is None or setting.low <= value <= setting.high)
        assert result.successful == fits, (name, value, result)
        assert node.get_parameter(name).value == (value if fits else before)
        taken = scans_taken(node)
        assert spin_until(executor, lambda: scans_taken(node) > taken, REPLY_S)

    try:
        check()
    finally:
        executor.remove_node(node)
        executor.shutdown()


# --- (b) the planner fed bad messages over DDS ------------------------------------------

WORLD = load_world('two_walls')
WALLS = WallGeometry.of(WORLD.segments(include_bounds=True), WORLD.wall_thickness_m / 2)
ANGLES = beam_angles(WORLD.sensor)
SPECIAL = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-30, 1e30]
BIG = 100_000


class Driver(Node):
    """Plays scan, odom, goal and paths to the planner and hears its cmd_vel."""

    def __init__(self, context, namespace):
        super().__init__('driver', context=context, namespace=namespace)
        self.twists = []
        self.create_subscription(Twist, 'cmd_vel', self.twists.append, 50)
        self.scan_pub = self.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)
        self.odom_pub = self.create_publisher(Odometry, 'odom', 10)
        self.goal_pub = self.create_publisher(PoseStamped, 'goal_pose', 10)
        self.route_pub = self.create_publisher(Path, 'ehpf/evolved_path', LATCHED)
        self.proven_pub = self.create_publisher(Path, 'ehpf/proven_path', LATCHED)


@pytest.fixture
def planner_rig(ros_context, ros_namespace, spin_until):
    """Return (planner, driver, play): play sends one set of messages, returns the answer."""
    node = Planner(context=ros_context, namespace=ros_namespace)
    driver = Driver(ros_context, ros_namespace)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(driver)
    assert spin_until(executor, lambda: driver.scan_pub.get_subscription_count() > 0, REPLY_S)
    clock = {'stamp_s': 0.0}

    def play(scan, pose=WORLD.start, goal=None, path=None, reply_s=REPLY_S):
        clock['stamp_s'] += 0.1
        stamp = clock['stamp_s']
        if goal is not None:
            driver.goal_pub.publish(conv.pose_stamped_message(goal, stamp))
        if path is not None:
            driver.proven_pub.publish(path)
            driver.route_pub.publish(path)
        driver.odom_pub.publish(conv.odometry_message(pose, np.zeros(3), stamp))
        scan.header.stamp = conv.stamp_from_seconds(stamp)
        count = len(driver.twists)
        driver.scan_pub.publish(scan)
        assert spin_until(executor, lambda: len(driver.twists) > count, reply_s), \
            'the planner did not answer the scan'
        twist = driver.twists[-1]
        assert conv.twist_is_finite(twist), twist
        return twist

    yield node, driver, play
    executor.shutdown()
    driver.destroy_node()
    node.destroy_node()


def scan_message(ranges, angle_min=float(ANGLES[0]), increment=beam_increment(WORLD.sensor),
                 declared=None, range_min=0.02, range_max=WORLD.sensor.range_m):
    """Return a LaserScan of ``ranges``, declaring ``declared`` beams by its angles."""
    msg = conv.laser_scan_message(np.asarray(ranges, dtype=float), 0.0, 'base_scan',
                                  angle_min, increment, range_min, range_max)
    if declared is not None and math.isfinite(angle_min) and math.isfinite(increment):
        msg.angle_max = float(np.float32(angle_min + (declared - 1) * increment))
    return msg


def clean_ranges_at(pose, beams=len(ANGLES)):
    """Return the ranges the world shows at ``pose`` for ``beams`` beams round the circle."""
    angles = np.linspace(ANGLES[0], ANGLES[0] + 2 * math.pi, beams, endpoint=False)
    return cast_rays(np.asarray(pose[:2], float), angles + pose[2], WALLS,
                     WORLD.sensor.range_m)


@st.composite
def message_sets(draw):
    """Return the keyword arguments of one ``play``: a scan, maybe odd pose, goal, path."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    beams = draw(st.sampled_from([0, 1, 2, len(ANGLES), 1000]))
    ranges = clean_ranges_at(WORLD.start, max(beams, 1))[:beams]
    broken = rng.random(beams) < draw(st.sampled_from([0.0, 0.1, 1.0]))
    ranges[broken] = rng.choice(SPECIAL, int(broken.sum()))
    increment = draw(st.one_of(st.just(2 * math.pi / max(beams, 1)),
                               st.sampled_from([0.0, -0.01, 1e-20, math.nan, math.inf]),
                               st.floats(-1.0, 1.0, width=32)))
    declared = draw(st.one_of(st.none(), st.integers(0, 2000)))
    scan = scan_message(ranges, draw(st.sampled_from([float(ANGLES[0]), 0.0, math.nan])),
                        increment, declared,
                        draw(st.sampled_from([0.02, 0.0, -1.0, math.nan, math.inf])),
                        draw(st.sampled_from([WORLD.sensor.range_m, 0.0, math.inf, -1.0,
                                              math.nan])))
    pose = draw(st.one_of(st.just(WORLD.start), st.tuples(
        *[st.sampled_from([1.0, 7.9, math.nan, math.inf, -1e30])] * 3)))
    goal = draw(st.one_of(st.none(), st.tuples(
        st.sampled_from([1.01, -5.0, 5.0, math.nan, math.inf, 1e30]),
        st.sampled_from([1.35, 100.0, 4.0, math.nan]))))
    count = draw(st.sampled_from([None, 0, 1, 2]))
    path = None
    if count is not None:
        points = rng.uniform(0.0, 10.0, (count, 2))
        if count and draw(st.booleans()):
            points[0, 0] = draw(st.sampled_from([math.nan, math.inf]))
        path = conv.path_message(points, 0.0)
    return {'scan': scan, 'pose': pose, 'goal': goal, 'path': path}


def test_the_planner_answers_every_bad_message_with_a_finite_twist(planner_rig):
    """Drawn scans, odometry, goals and paths: a finite Twist for each scan, the node lives."""
    node, driver, play = planner_rig

    @settings(max_examples=ROS_EXAMPLES)
    @given(messages=message_sets())
    def check(messages):
        play(**messages)

    check()
    twist = play(scan_message(clean_ranges_at(WORLD.start)), goal=WORLD.goal)
    assert conv.twist_is_finite(twist)
    assert node.navigator.state in (PlannerState.DRIVING, PlannerState.PLANNING,
                                    PlannerState.INVALID_INPUT, PlannerState.UNREACHABLE)


def test_the_planner_takes_huge_messages(planner_rig):
    """100 000 beams, declared or not, and a Path of 100 000 poses: answered, finite."""
    node, driver, play = planner_rig
    big = clean_ranges_at(WORLD.start, BIG)
    play(scan_message(big, increment=2 * math.pi / BIG))
    twist = play(scan_message(big[:-1], increment=2 * math.pi / BIG, declared=BIG))
    assert (twist.linear.x, twist.angular.z) == (0.0, 0.0)
    assert node.navigator.state is PlannerState.INVALID_INPUT
    assert f'{BIG - 1} ranges for {BIG}' in node.navigator.message
    points = np.column_stack([np.linspace(8.0, 2.0, BIG), np.linspace(7.9, 1.4, BIG)])
    play(scan_message(clean_ranges_at(WORLD.start)), path=conv.path_message(points, 0.0),
         reply_s=HUGE_REPLY_S)
    # A declaration of 63 million beams over the circle is refused, not allocated.
    twist = play(scan_message(big, angle_min=0.0, increment=1e-7,
                              declared=int(2 * math.pi / 1e-7)))
    assert 'declare no beams' in node.navigator.message
