"""
Fuzzing the planner's inputs without ROS: the Navigator and the message conversions.

Hypothesis drives :class:`ehpf_ros.planning.navigator.Navigator` with sequences of scans (NaN,
+inf, -inf, negative and zero ranges, beam angles that disagree with the ranges, 0 to 100 000
beams), poses with NaN and inf, stamps out of order, and goals inside walls, outside the bounds or
not finite (:meth:`Navigator.set_goal`). Whatever comes, a step never raises, its command is a
finite (linear, angular) pair within the controller's limits, and a refused input stops the
robot with INVALID_INPUT and a message saying why. The conversions of
:mod:`ehpf_ros.nodes.conversions` that turn LaserScan, Odometry, Twist, Path and PoseStamped into
arrays take degenerate messages without raising.

Hypothesis runs the profile ``EHPF_HYPOTHESIS_PROFILE`` names (``ci`` by default,
or ``long``), registered in ``conftest.py``.
"""

import array
import math

import numpy as np
import pytest
from conftest import costly_examples
from geometry_msgs.msg import PoseStamped, Twist
from hypothesis import example, given, settings, strategies as st
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import LaserScan

from ehpf_ros.nodes import conversions as conv
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.model import load_world


WORLD = load_world('two_walls')
WALLS = WallGeometry.of(WORLD.segments(include_bounds=True), WORLD.wall_thickness_m / 2)
CONFIG = NavigatorConfig()
BIG = 100_000  # beams of the largest scans
SPECIAL = np.array([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-300, 1e300, -1e300, 5e-324])
# States in which a refused scan leaves the state as it is (the attempt is over or waiting).
KEEPS_STATE = {PlannerState.GOAL_REACHED, PlannerState.UNREACHABLE, PlannerState.FINISHED,
               PlannerState.WAITING_FOR_ROUTE}
TOLERANCE = 1e-9

# --- strategies -------------------------------------------------------------------------

finite_or_not = st.one_of(st.floats(-50.0, 50.0), st.sampled_from(
    [math.nan, math.inf, -math.inf, 1e300, -1e300]))


@st.composite
def poses(draw):
    """Return a pose near the start, anywhere in the world, inside a wall, or not finite."""
    kind = draw(st.sampled_from(['start', 'near', 'anywhere', 'in_wall', 'bad']))
    x, y, yaw = WORLD.start
    if kind == 'near':
        x += draw(st.floats(-0.5, 0.5))
        y += draw(st.floats(-0.5, 0.5))
        yaw = draw(st.floats(-10.0, 10.0))
    elif kind == 'anywhere':
        x0, y0, x1, y1 = WORLD.bounds
        x, y = draw(st.floats(x0 - 1, x1 + 1)), draw(st.floats(y0 - 1, y1 + 1))
    elif kind == 'in_wall':
        x1, y1, x2, y2 = WORLD.walls[draw(st.integers(0, len(WORLD.walls) - 1))]
        t = draw(st.floats(0.0, 1.0))
        x, y = x1 + t * (x2 - x1), y1 + t * (y2 - y1)
    elif kind == 'bad':  # far finite poses: test_a_pose_far_outside_the_bounds_is_refused
        odd = st.one_of(st.floats(-50.0, 50.0), st.sampled_from([math.nan, math.inf, -math.inf]))
        x, y, yaw = draw(odd), draw(odd), draw(finite_or_not)
    return (x, y, yaw)


@st.composite
def scans(draw, pose):
    """Return (angles, ranges, range_min) of a scan at ``pose``, honest or broken."""
    beams = draw(st.one_of(st.sampled_from([0, 1, 2, 3, 360, 361, 720, BIG]),
                           st.integers(0, 2000)))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    layout = draw(st.sampled_from(['circle', 'narrow', 'shuffled', 'repeated', 'random']))
    if layout == 'circle':
        angles = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    elif layout == 'narrow':
        angles = np.linspace(-math.pi / 2, math.pi / 2, beams)
    elif layout == 'shuffled':
        angles = rng.permutation(np.linspace(-math.pi, math.pi, beams, endpoint=False))
    elif layout == 'repeated':
        angles = np.full(beams, draw(st.floats(-10.0, 10.0)))
    else:
        angles = rng.uniform(-20.0, 20.0, beams)
    x, y, yaw = pose
    if all(math.isfinite(v) for v in pose) and abs(x) < 100 and abs(y) < 100:
        ranges = cast_rays(np.array([x, y]), angles + yaw, WALLS, WORLD.sensor.range_m)
    else:
        ranges = rng.uniform(0.0, 3.0, beams)
    corruption = draw(st.sampled_from([0.0, 0.0, 0.01, 0.3, 1.0]))
    hit = rng.random(beams) < corruption
    ranges[hit] = rng.choice(SPECIAL, int(hit.sum()))
    if draw(st.booleans()) and beams:
        ranges[:] = draw(st.sampled_from(list(SPECIAL)))  # every beam the same oddity
    mismatch = draw(st.sampled_from([0, 0, 0, 1, -1, 7]))
    if mismatch > 0:
        ranges = np.concatenate([ranges, np.ones(mismatch)])
    elif mismatch < 0:
        ranges = ranges[:mismatch]
    if draw(st.integers(0, 9)) == 0 and beams:
        angles = angles.copy()
        angles[rng.integers(beams)] = draw(st.sampled_from([math.nan, math.inf]))
    if draw(st.integers(0, 19)) == 0:
        ranges = ranges.reshape(-1, 1)  # not 1-D
    # NaN is left to test_a_nan_range_min_keeps_negative_readings_as_returns (a known bug).
    range_min = draw(st.sampled_from([0.0, 0.0, 0.05, 1.0, -1.0, math.inf]))
    return angles, ranges, range_min


goals = st.one_of(
    st.tuples(st.floats(-5.0, 20.0), st.floats(-5.0, 20.0)),  # inside, outside, near walls
    st.builds(lambda i, t: (WORLD.walls[i][0] + t * (WORLD.walls[i][2] - WORLD.walls[i][0]),
                            WORLD.walls[i][1] + t * (WORLD.walls[i][3] - WORLD.walls[i][1])),
              st.integers(0, len(WORLD.walls) - 1), st.floats(0.0, 1.0)),  # inside a wall
    st.tuples(finite_or_not, finite_or_not),
    st.sampled_from([(), (1.0,), (1.0, 2.0, 3.0), None]))  # not an (x, y)


@st.composite
def episodes(draw):
    """Return a list of actions: ('scan', stamp, pose, scan) or ('goal', stamp, goal)."""
    actions, stamp = [], 0.0
    for _ in range(draw(st.integers(1, 6))):
        stamp_step = draw(st.sampled_from([0.1, 0.1, 0.1, 0.0, -0.5, 5.0]))
        stamp += stamp_step
        if draw(st.integers(0, 3)) == 0:
            actions.append(('goal', stamp, draw(goals)))
        else:
            pose = draw(poses())
            actions.append(('scan', stamp, pose, draw(scans(pose))))
    return actions


# --- the navigator ----------------------------------------------------------------------

def assert_finite_command(step):
    """Check that a step's command is a finite (v, w) within the controller's limits."""
    command = step.command
    assert isinstance(command, tuple) and len(command) == 2, command
    v, w = command
    assert math.isfinite(v) and math.isfinite(w), command
    assert abs(v) <= CONFIG.controller.max_linear_mps + TOLERANCE, command
    assert abs(w) <= CONFIG.controller.max_angular_radps + TOLERANCE, command


def must_refuse(stamp, last_stamp, pose, scan) -> bool:
    """Return whether a scan is malformed so that any navigator must refuse it."""
    angles, ranges, _ = scan
    if last_stamp is not None and not stamp > last_stamp:
        return True
    if not all(math.isfinite(v) for v in pose):
        return True
    if ranges.ndim != 1 or len(angles) == 0 or len(angles) != len(ranges):
        return True
    if not np.all(np.isfinite(angles)):
        return True
    with np.errstate(invalid='ignore'):
        return not np.any(ranges >= 0.0) and not np.any(ranges == np.inf)


def one_direction(pose, scan) -> bool:
    """Tell whether a well-formed scan looks in a single world direction (a known bug)."""
    angles, ranges, _ = scan
    if not np.isfinite(pose[2]) or ranges.ndim != 1 or len(angles) != len(ranges):
        return False
    world = np.asarray(angles, dtype=float) + pose[2]
    return len(world) > 0 and bool(np.all(world == world[0]))


def run_episode(actions):
    """Feed the actions to a fresh navigator, checking every step; return the navigator."""
    navigator = Navigator(RobotModel.of(WORLD), CONFIG)
    for action in actions:
        if action[0] == 'goal':
            _, stamp, goal = action
            step = navigator.set_goal(goal, stamp)
            assert_finite_command(step)
            assert step.statuses, 'a goal is always answered with a status'
            if navigator.goal is None:
                assert navigator.state is PlannerState.INVALID_INPUT
                assert navigator.message.startswith('goal refused: ')
                assert step.logs and step.logs[-1][0] == 'error'
            else:
                assert np.all(np.isfinite(navigator.goal))
                assert navigator.state is PlannerState.PLANNING
            continue
        _, stamp, pose, scan = action
        if one_direction(pose, scan):
            continue  # test_a_scan_in_one_direction_is_refused: a known bug, kept apart
        before, last_stamp = navigator.state, navigator.last_stamp_s
        step = navigator.step(stamp, pose, *scan)
        assert_finite_command(step)
        if must_refuse(stamp, last_stamp, pose, scan):
            assert not step.accepted
        if not step.accepted:
            assert step.command == (0.0, 0.0)
            assert step.logs and step.logs[-1][0] == 'warn' and step.logs[-1][1]
            assert step.statuses and step.statuses[-1].message
            if before in KEEPS_STATE:
                assert navigator.state is before
            else:
                assert navigator.state is PlannerState.INVALID_INPUT
            assert navigator.last_stamp_s == last_stamp  # a refused scan is not used
        for status in step.statuses:
            assert status.message
    return navigator


@given(actions=episodes())
@example(actions=[('scan', 1.0, WORLD.start, (np.zeros(0), np.zeros(0), 0.0))])
@example(actions=[('scan', 1.0, WORLD.start,
                   (np.linspace(-3.1, 3.1, BIG), np.full(BIG, math.nan), 0.0))])
@example(actions=[('scan', 1.0, WORLD.start,
                   (np.linspace(-3.1, 3.1, 360), np.full(359, 1.0), 0.0))])
@example(actions=[('scan', 1.0, (math.nan, 1.0, 0.0),
                   (np.linspace(-3.1, 3.1, 360), np.full(360, 1.0), 0.0))])
@example(actions=[('goal', 0.0, (math.nan, 1.0)), ('goal', 0.0, (100.0, 1.0)),
                  ('goal', 0.0, WORLD.walls[0][:2])])
def test_navigator_never_raises_and_commands_stay_finite(actions):
    """Any sequence of scans, poses and goals: finite commands, refusals with a reason."""
    run_episode(actions)


@given(seed=st.integers(0, 2 ** 32 - 1), fraction=st.sampled_from([0.0, 0.1, 0.5, 0.9]))
@settings(max_examples=costly_examples(10, 3))
def test_a_huge_scan_is_answered(seed, fraction):
    """A 100 000-beam scan of the world, some beams invalid, is used and answered."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(-math.pi, math.pi, BIG, endpoint=False)
    ranges = cast_rays(np.array(WORLD.start[:2]), angles + WORLD.start[2], WALLS,
                       WORLD.sensor.range_m)
    broken = rng.random(BIG) < fraction
    ranges[broken] = rng.choice([math.nan, math.inf, -math.inf, -1.0], int(broken.sum()))
    navigator = Navigator(RobotModel.of(WORLD), CONFIG)
    step = navigator.step(1.0, WORLD.start, angles, ranges, 0.0)
    assert_finite_command(step)
    assert step.accepted, navigator.message
    assert navigator.state is not PlannerState.INVALID_INPUT
    if fraction == 0.0:  # the clean scan of the start: a plan, and a command to follow it
        assert navigator.state is PlannerState.DRIVING and step.plans
        assert step.command != (0.0, 0.0)


def test_refusals_are_checked():
    """The oracle of refusals is not vacuous: a good scan is used, a short one refused."""
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = cast_rays(np.array(WORLD.start[:2]), angles + WORLD.start[2], WALLS,
                       WORLD.sensor.range_m)
    navigator = run_episode([('scan', 1.0, WORLD.start, (angles, ranges, 0.0))])
    assert navigator.last_stamp_s == 1.0 and navigator.state is PlannerState.DRIVING
    navigator = run_episode([('scan', 1.0, WORLD.start, (angles, ranges[:-1], 0.0))])
    assert navigator.state is PlannerState.INVALID_INPUT
    assert '359 ranges for 360' in navigator.message


# Bugs the fuzzing found, each with its exact failing input.

def test_a_scan_in_one_direction_is_refused():
    """Beams that all share one direction span no field of view: refused, not planned on."""
    navigator = Navigator(RobotModel.of(WORLD), CONFIG)
    step = navigator.step(0.1, WORLD.start, np.array([0.0, 0.0]),
                          np.array([math.inf, math.inf]), 0.0)
    assert_finite_command(step)
    assert not step.accepted and navigator.state is PlannerState.INVALID_INPUT


def test_a_nan_range_min_keeps_negative_readings_as_returns():
    """A negative reading is invalid whatever range_min says: the scan has no valid beam."""
    navigator = Navigator(RobotModel.of(WORLD), CONFIG)
    # The fuzzed input had one beam; two, so that the scan spans a field of view.
    step = navigator.step(0.1, WORLD.start, np.array([-math.pi / 2, 0.0]),
                          np.array([-1e300, -1e300]), math.nan)
    assert not step.accepted and 'no valid beam' in navigator.message


def test_a_non_finite_stamp_is_refused():
    """A scan stamped NaN is refused; the next, properly stamped, is used."""
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = cast_rays(np.array(WORLD.start[:2]), angles + WORLD.start[2], WALLS,
                       WORLD.sensor.range_m)
    navigator = Navigator(RobotModel.of(WORLD), CONFIG)
    assert not navigator.step(math.nan, WORLD.start, angles, ranges).accepted
    assert navigator.step(1.0, WORLD.start, angles, ranges).accepted


def test_a_pose_far_outside_the_bounds_is_refused():
    """Odometry far outside the workspace is refused with INVALID_INPUT."""
    navigator = Navigator(RobotModel.of(WORLD), CONFIG)
    step = navigator.step(0.1, (0.0, 1e300, 0.0), np.array([-math.pi, 0.0]),
                          np.array([1.91088506, 0.80936014]), 0.0)
    assert not step.accepted and navigator.state is PlannerState.INVALID_INPUT


# --- the conversions --------------------------------------------------------------------

float32s = st.floats(width=32)  # NaN, +-inf and everything a float32 field can hold


@st.composite
def laser_scans(draw):
    """Return a LaserScan with any angles, limits and ranges (up to 100 000 of them)."""
    msg = LaserScan()
    msg.angle_min, msg.angle_max = draw(float32s), draw(float32s)
    msg.angle_increment = draw(st.one_of(float32s, st.sampled_from(
        [0.0, -0.0, 1e-45, -1e-45, 2 * math.pi / 360])))
    msg.range_min, msg.range_max = draw(float32s), draw(float32s)
    size = draw(st.sampled_from([0, 1, 2, 360, BIG]))
    ranges = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1))).choice(
        np.concatenate([SPECIAL, [0.5, 1.5, 3.0]]).astype(np.float32), size)
    msg.ranges = array.array('f', ranges.tobytes())
    return msg


@given(msg=laser_scans())
@example(msg=LaserScan(angle_min=-3e38, angle_max=3e38, angle_increment=1e-45))
@example(msg=LaserScan(angle_min=0.0, angle_max=6.28, angle_increment=1e-7))  # 63 M angles
def test_laser_scan_conversions_take_any_scan(msg):
    """Ranges, angles, declared angles and range limits of any LaserScan, without raising."""
    ranges = conv.ranges_from_scan(msg)
    assert ranges.dtype == float and ranges.shape == (len(msg.ranges),)
    count = conv.declared_beam_count(msg)
    declared = conv.scan_angles(msg)
    if count is None:
        assert len(declared) == 0
    else:
        assert 1 <= count <= conv.MAX_DECLARED_BEAMS and len(declared) == count
        assert np.all(np.isfinite(declared))
    low, high = conv.scan_range_limits(msg)
    assert math.isfinite(low) and low >= 0.0 and high > 0.0
    assert isinstance(conv.scan_increment(msg), float)


@given(position=st.tuples(float32s, float32s, float32s),
       orientation=st.tuples(float32s, float32s, float32s, float32s),
       twist=st.tuples(*[st.floats(allow_nan=True)] * 6))
def test_odometry_and_twist_conversions_take_nan_and_inf(position, orientation, twist):
    """Pose, velocity and twist conversions return arrays; finiteness is told, not assumed."""
    msg = Odometry()
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = position
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = orientation
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = twist
    pose = conv.pose_from_odometry(msg)
    assert pose.shape == (3,)
    if all(math.isfinite(v) for v in position[:2] + orientation):
        assert np.all(np.isfinite(pose))
    assert conv.velocity_from_odometry(msg).shape == (3,)
    assert conv.twist_is_finite(t) == all(math.isfinite(v) for v in twist)
    assert len(conv.velocity_from_twist(t)) == 3
    goal = PoseStamped()
    goal.pose = p
    assert conv.goal_from_pose_stamped(goal).shape == (2,)


@given(count=st.sampled_from([0, 1, 2, BIG]), value=st.sampled_from(list(SPECIAL) + [1.0]))
@settings(max_examples=costly_examples(5, 4))
def test_paths_of_zero_one_and_many_poses(count, value):
    """A Path of 0, 1 or 100 000 poses (any coordinates) gives (N, 2) points."""
    msg = Path()
    pose = PoseStamped()
    pose.pose.position.x, pose.pose.position.y = float(value), 1.0
    msg.poses = [pose] * count
    points = conv.points_from_path(msg)
    assert points.shape == (count, 2)


@given(seconds=st.floats(allow_nan=True, allow_infinity=True))
@example(seconds=math.nan)
@example(seconds=1e10)  # beyond an int32 of seconds
def test_stamps_of_any_time_are_exact_or_refused(seconds):
    """A time becomes a stamp that reads back within a nanosecond, or a ValueError."""
    try:
        stamp = conv.stamp_from_seconds(seconds)
    except ValueError as error:
        assert 'no builtin_interfaces/Time' in str(error)
        assert not (math.isfinite(seconds) and abs(seconds) < 2 ** 31 - 1)
        return
    assert 0 <= stamp.nanosec < conv.NANOSECONDS_PER_SECOND
    assert conv.seconds_from_stamp(stamp) == pytest.approx(seconds, abs=2e-9, rel=1e-15)


def test_twist_of_a_command_is_what_was_commanded():
    """The one message the planner sends back carries the command unchanged."""
    msg = conv.twist_message(0.25, -1.5)
    assert isinstance(msg, Twist)
    assert conv.velocity_from_twist(msg) == (0.25, 0.0, -1.5)
