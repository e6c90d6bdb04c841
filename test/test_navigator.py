"""The navigator driven directly by the physics world and its lidar, as the lockstep system."""

import math
from dataclasses import replace
from types import SimpleNamespace

from conftest import load_bench
import numpy as np
import pytest

from ehpf_ros.evaluation.offline import drive_attempt, PHYSICS_DT_S, world_physics
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.evaluation.worldgen import backslide_suite, random_world
from ehpf_ros.learning.clearance import Clearance, WALL_MARGIN_M
from ehpf_ros.learning.known_way import ProvenPaths, route_model
from ehpf_ros.learning.routes import Mode
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.exploring import DEARER_M, Explorer, Outcome
from ehpf_ros.planning.checks import expected_return, goal_enclosed, MIN_EXPECTED_CELLS
from ehpf_ros.planning.control import lookahead_point
from ehpf_ros.planning.local_planner import PlannerConfig
from ehpf_ros.planning.local_problem import line_samples
from ehpf_ros.planning.navigator import ALIGN_RAD, Navigator, NavigatorConfig
from ehpf_ros.planning.projection import ProjectionMethod
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.route_following import refusal, RouteFollower, RouteKind
from ehpf_ros.planning.scan_view import ScanView
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.sim.physics import cast_rays, Lidar, PhysicsWorld, WallGeometry
from ehpf_ros.world.model import load_world, path_length, Sensor, World, wrap_angle
from ehpf_ros.world.scan import clean_ranges

SHORTEST_M = {'two_walls': 12.12, 'house': 11.88}  # shortest_path(world).length_m


def lidar_of(world, physics):
    """Return the lidar of ``world`` that scans the walls of ``physics``."""
    return Lidar(world.sensor, physics.wall_geometry())


def drive(world, navigator, physics=None, max_s=150.0):
    """
    Run scan -> step -> command -> physics until the attempt ends; return physics and steps.

    ``physics`` (a fresh physics world of ``world`` when None) is driven on as it stands.
    """
    if physics is None:
        physics, lidar = world_physics(world)
    else:
        lidar = lidar_of(world, physics)
    return physics, drive_attempt(navigator, physics, lidar, max_s - physics.time_s).steps


@pytest.fixture(scope='module')
def two_walls():
    """Return the world and the navigator and physics after its first attempt."""
    world = load_world('two_walls')
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2))
    physics, steps = drive(world, navigator)
    return world, navigator, physics, steps


def test_shortest_reference_lengths():
    """The reference lengths the ratios below divide by."""
    for name, length in SHORTEST_M.items():
        assert shortest_path(load_world(name)).length_m == pytest.approx(length, abs=0.01)


def test_two_walls_first_attempt_reaches_the_goal_short_and_clear(two_walls):
    """The goal, no contact, at most 1.35 x the shortest path (1.30 here), clear of the walls."""
    world, navigator, physics, steps = two_walls
    assert navigator.state is PlannerState.GOAL_REACHED
    assert physics.contacts == 0
    path = navigator.path.points
    assert np.linalg.norm(path[-1] - world.goal) <= navigator.config.goal_tolerance_m
    assert path_length(path) <= 1.35 * SHORTEST_M['two_walls']  # perturbed: the test below
    assert min_clearance(world, path) > 0.05
    # Every local field became a q_p but those of plans not taken: a plan that a later one of
    # its scan replaced (the narrow look, a turn back given up for the way on ahead) and a plan
    # on the horizon that kept the segment; and the goal came into view before the end.
    not_taken = sum(plan.has_field for step in steps if step.plans
                    for plan in (step.plans if step.segment is None else step.plans[:-1]))
    assert not_taken < 0.2 * navigator.local_fields
    assert len(navigator.projected_points) == navigator.local_fields - not_taken
    assert 0 < navigator.explorer.fields_before_goal_in_view < navigator.local_fields
    # One command per scan, and the statuses: driving, then the goal with the attempt's figures.
    assert all(len(s.command) == 2 for s in steps)
    end = steps[-1].statuses[-1]
    assert end.state is PlannerState.GOAL_REACHED and end.attempt == 1
    assert end.path_length_m == pytest.approx(path_length(path))
    assert end.local_fields == navigator.local_fields
    # Tracking scans read the returns only: the full local problem is built on few scans.
    assert navigator.local_fields <= navigator.problems_built < 0.2 * navigator.scans_used


def test_two_walls_first_attempts_from_perturbed_starts_all_stay_within_1_5():
    """
    Starts moved by 5 cm in x and y and turned by 10 degrees: every attempt is short and clear.

    The line of sight meets both walls near their middles, a tie between their ends: without
    the look at the known geometry, such small changes flipped the route and the ratio jumped
    between 1.4 and 2.3. The distribution is printed. The starts are the first attempt bench's.
    """
    ratios = []
    for _, moved in load_bench('first_attempt_bench').perturbed_starts(load_world('two_walls')):
        start = moved.start
        navigator = Navigator(RobotModel.of(moved), NavigatorConfig(attempts=1))
        physics, _ = drive(moved, navigator)
        assert navigator.state is PlannerState.FINISHED, start
        assert physics.contacts == 0, start
        path = navigator.path.points
        assert path[0] == pytest.approx(start[:2])
        assert min_clearance(moved, path) > 0.0, start
        ratios.append(navigator.path.length_m / shortest_path(moved).length_m)
    ratios = np.array(ratios)
    print(f'two_walls perturbed starts: {len(ratios)} attempts, ratio min {ratios.min():.3f} '
          f'median {np.median(ratios):.3f} max {ratios.max():.3f}')
    # Here min 1.224, median 1.265, max 1.471 (1.223, 1.262, 1.362 while the visited penalty
    # summed a cone per scan position, which held the robot to the north-west end of the
    # second wall from more of these starts); 1.198, 1.245 and 1.333 without the receding
    # horizon, whose plans every half metre (a third of this short range) meet the tie more
    # often (max 1.458 where they switched ways for any saving, replan_switch_margin_m 0; 1.384
    # where the margin held on the horizon only, not on reaching q_p). Over
    # the suite's families it shortens attempt 1 (README).
    assert ratios.max() <= 1.5  # the target


def test_house_first_attempt_with_a_half_circle_sensor():
    """house: 3 m, 180 degree sensor, doors 0.9 m: the goal without contact, <= 1.4 x, clear."""
    world = load_world('house')
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    physics, steps = drive(world, navigator)
    assert steps[-1].statuses[-1].state is PlannerState.FINISHED
    assert physics.contacts == 0
    assert path_length(navigator.path.points) <= 1.4 * SHORTEST_M['house']  # 1.13-1.37 perturbed
    assert min_clearance(world, navigator.path.points) > 0.05


@pytest.mark.parametrize('fault', [{'noise_std_m': 0.05}, {'spurious_probability': 0.01}],
                         ids=['range noise 5 cm', 'spurious returns on 1 % of the beams'])
def test_house_first_attempt_with_a_faulty_lidar_reaches_the_goal_clear_of_the_walls(fault):
    """A cheap lidar's noise, and dust: the scans are smoothed and the lone returns checked."""
    world = load_world('house')
    physics, _ = world_physics(world)
    lidar = Lidar(world.sensor, physics.wall_geometry(), seed=3, **fault)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    attempt = drive_attempt(navigator, physics, lidar, 150.0)
    assert navigator.state is PlannerState.FINISHED and attempt.contacts == 0
    # Within 1.5 x the shortest path (fault-free it drives 1.11 x); before, both ran out of time
    # or gave up as unreachable.
    assert navigator.path.length_m <= 1.5 * SHORTEST_M['house']
    assert min_clearance(world, navigator.path.points) > 0.0


def test_a_narrow_sensor_set_down_facing_away_turns_to_the_way_on_before_its_first_plan():
    """
    two_walls with a 180 degree sensor: the robot starts facing away from the goal.

    It turns on the spot first, and makes its first plan facing the way on (here straight
    towards the goal: its first scan shows only the corner behind it); then it reaches the goal.
    """
    world = replace(load_world('two_walls'), sensor=Sensor(1.5, math.pi, 180))
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    physics, lidar = world_physics(world)
    poses = []
    steps = drive_attempt(navigator, physics, lidar, 150.0,
                          on_scan=lambda pose, *_: poses.append(pose)).steps
    first = next(k for k, step in enumerate(steps) if step.plans)
    assert first > 0 and all(step.command[0] == 0.0 for step in steps[:first])
    to_goal = math.atan2(*(np.subtract(world.goal, world.start[:2])[::-1]))
    assert abs(wrap_angle(world.start[2] - to_goal)) > math.radians(170)  # facing away
    assert abs(wrap_angle(poses[first][2] - to_goal)) < math.radians(20)
    assert navigator.state is PlannerState.FINISHED and physics.contacts == 0


def facing_the_first_segment():
    """Return two_walls' robot, its lidar and the start pose facing the first segment ahead."""
    world = load_world('two_walls')
    lidar = Lidar(world.sensor, WallGeometry.of(world.segments(), world.wall_thickness_m / 2))
    robot = RobotModel.of(world)
    first = Navigator(robot).step(0.0, world.start, lidar.angles, lidar.scan(world.start))
    ahead = lookahead_point(first.segment, 0, first.segment[0], 0.3) - world.start[:2]
    return robot, lidar, (world.start[0], world.start[1], math.atan2(ahead[1], ahead[0]))


def test_a_new_segment_far_off_the_heading_is_turned_to_first():
    """30 degrees off the first segment: a turn on the spot, where pure pursuit drives off."""
    robot, lidar, facing = facing_the_first_segment()
    pose = (facing[0], facing[1], facing[2] + math.radians(30))
    for align, turns in ((ALIGN_RAD, True), (None, False)):
        step = Navigator(robot, NavigatorConfig(align_rad=align)).step(
            0.0, pose, lidar.angles, lidar.scan(pose))
        ahead = lookahead_point(step.segment, 0, step.segment[0], 0.3) - pose[:2]
        error = wrap_angle(math.atan2(ahead[1], ahead[0]) - pose[2])
        assert ALIGN_RAD < abs(error) < math.radians(50)  # pure pursuit would drive here
        if turns:
            assert step.command == (0.0, math.copysign(1.5, error))
        else:
            assert step.command[0] > 0.0


def test_a_late_scan_is_planned_where_it_was_taken_and_answered_where_the_robot_is():
    """The odometry says the robot turned 30 degrees since the scan: the same segment, a turn."""
    robot, lidar, pose = facing_the_first_segment()
    on_time = Navigator(robot).step(0.0, pose, lidar.angles, lidar.scan(pose))
    assert on_time.command[0] > 0.0  # facing the segment: it drives
    for turned in (math.radians(30), math.radians(-30)):
        now = (pose[0] + 0.02, pose[1] + 0.02, pose[2] + turned)
        late = Navigator(robot).step(0.0, pose, lidar.angles, lidar.scan(pose), now_pose=now)
        np.testing.assert_array_equal(late.segment, on_time.segment)
        assert late.command == (0.0, math.copysign(1.5, -turned))
    for unusable in (None, (math.nan, 0.0, 0.0), (1.0, 2.0)):
        step = Navigator(robot).step(0.0, pose, lidar.angles, lidar.scan(pose),
                                     now_pose=unusable)
        assert step.command == on_time.command


def test_next_attempt_follows_a_given_route():
    """
    Attempt 2 along the shortest route (0.1 m off the walls): near its length, no contact.

    A navigator with no attempt before, so no known way to weigh the route against (that
    weighing is route_following's, tested there): the route is followed as given.
    """
    world = load_world('two_walls')
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2))
    physics = PhysicsWorld(world, PHYSICS_DT_S)
    route = shortest_path(world, extra_clearance_m=0.1).path
    navigator.wait_for_route(0.0)
    begun = navigator.begin_attempt(route, 0.0)
    assert begun.statuses[-1].state is PlannerState.PLANNING
    assert 'following an evolved route' in begun.statuses[-1].message
    physics, steps = drive(world, navigator, physics, max_s=physics.time_s + 100.0)
    assert steps[-1].statuses[-1].state is PlannerState.FINISHED
    assert physics.contacts == 0
    assert navigator.attempt == 2 and navigator.follower.record.replans == 0
    assert path_length(navigator.path.points) <= 1.05 * path_length(route)


def test_a_route_through_unseen_walls_is_replanned_on_the_way():
    """A straight route through both walls: replanned from the sensed map, goal, no contact."""
    world = load_world('two_walls')
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2))
    navigator.attempt = 0  # begin_attempt makes it attempt 1, following the route
    navigator.begin_attempt(np.array([world.start[:2], world.goal]), 0.0)
    physics, _ = drive(world, navigator)
    assert navigator.state is PlannerState.GOAL_REACHED
    assert physics.contacts == 0
    assert navigator.follower.record.replans >= 2  # once per wall at least
    # It knows no more than attempt 1 does, and goes the way the map shows as it unfolds.
    assert path_length(navigator.path.points) <= 1.45 * SHORTEST_M['two_walls']  # 1.35 here


def bad(navigator, *args):
    """Return the step of a bad input, after checking it stops the robot and says so."""
    step = navigator.step(*args)
    assert step.command == (0.0, 0.0) and not step.accepted
    assert step.statuses[-1].state is PlannerState.INVALID_INPUT
    assert step.logs and step.logs[-1][0] == 'warn'
    return step.statuses[-1].message


def test_a_silent_scan_is_refused_near_walls_seen_lately_and_taken_where_they_may_have_gone():
    """All beams without a return: a fault beside a wall seen now, a change beside an old one."""
    world = load_world('two_walls')
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2))
    _, lidar = world_physics(world)
    pose, angles = (6.5, 5.5, 0.0), lidar.angles  # 0.62 m from a wall, the outer ones far
    silent = np.full(len(angles), np.inf)
    assert navigator.step(1.0, pose, angles, lidar.scan(pose)).accepted
    assert 'no beam returned' in bad(navigator, 1.1, pose, angles, silent)
    assert 'no beam returned' in bad(navigator, 30.0, pose, angles, silent)  # same attempt
    navigator.wait_for_route(30.0)
    navigator.begin_attempt(None, 30.0)
    # The next attempt, long after the walls in view were last seen: they may have gone.
    assert navigator.step(30.1, pose, angles, silent).accepted
    assert navigator.step(30.2, pose, angles, lidar.scan(pose)).accepted
    assert 'no beam returned' in bad(navigator, 30.3, pose, angles, silent)  # seen again now


def test_bad_input_is_refused_with_the_reason():
    """Each bad input stops the robot with INVALID_INPUT and its reason; good input resumes."""
    world = load_world('two_walls')
    navigator = Navigator(RobotModel.of(world))
    physics, lidar = world_physics(world)
    pose, angles, ranges = physics.pose, lidar.angles, lidar.scan(physics.pose)
    assert navigator.step(1.0, pose, angles, ranges).command != (0.0, 0.0)
    assert 'no beams' in bad(navigator, 1.1, pose, [], [])
    assert 'no beam returned' in bad(navigator, 1.2, pose, angles, np.full(360, np.inf))
    assert 'all NaN' in bad(navigator, 1.3, pose, angles, np.full(360, np.nan))
    assert '359 ranges for 360' in bad(navigator, 1.4, pose, angles, ranges[:-1])
    assert 'not newer' in bad(navigator, 0.9, pose, angles, ranges)
    assert 'not a finite pose' in bad(navigator, 1.5, (np.nan, 1.0, 0.0), angles, ranges)
    resumed = navigator.step(1.6, pose, angles, ranges)
    assert resumed.command != (0.0, 0.0) and resumed.statuses[-1].state is PlannerState.DRIVING


def test_bad_goals_are_refused_and_a_sensed_wall_goal_too():
    """Outside, in the outer wall, in a sensed wall: refused; the robot then stands still."""
    world = load_world('two_walls')
    navigator = Navigator(RobotModel.of(world))
    physics, lidar = world_physics(world)
    navigator.step(1.0, physics.pose, lidar.angles, lidar.scan(physics.pose))
    for goal, words in (((11.0, 2.0), 'outside the bounds'), ((5.0, 9.47), 'outer wall'),
                        ((np.nan, 1.0), 'not a finite'),
                        ((9.99, 7.9), 'outer wall')):
        step = navigator.set_goal(goal, 1.0)
        assert step.statuses[-1].state is PlannerState.INVALID_INPUT
        assert words in step.statuses[-1].message and navigator.goal is None
    step = navigator.step(1.1, physics.pose, lidar.angles, lidar.scan(physics.pose))
    assert step.command == (0.0, 0.0) and navigator.state is PlannerState.INVALID_INPUT
    # Put the robot where it sees wall 1, and ask for a goal on it.
    physics.body.position = (7.0, 4.8)
    navigator.step(1.2, physics.pose, lidar.angles, lidar.scan(physics.pose))
    step = navigator.set_goal((7.2, 5.713), 1.2)  # on wall 1's centre line, 0.9 m off
    assert 'inside a sensed obstacle' in step.statuses[-1].message
    step = navigator.set_goal((8.0, 7.0), 1.3)
    assert step.statuses[-1].state is PlannerState.PLANNING
    assert navigator.step(1.4, physics.pose, lidar.angles,
                          lidar.scan(physics.pose)).command != (0.0, 0.0)


def scan_views(world, count, seed):
    """Return ``count`` scan views at random collision-free poses of ``world``, seeded."""
    rng = np.random.default_rng(seed)
    _, lidar = world_physics(world)
    config = PlannerConfig(wall_margin_m=WALL_MARGIN_M)
    robot = RobotModel.of(world)
    x0, y0, x1, y1 = world.bounds
    views = []
    while len(views) < count:
        pose = (rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-math.pi, math.pi))
        if world.clearance(np.array([pose[:2]]))[0] < world.robot_radius_m + 0.02:
            continue
        ranges = lidar.scan(pose)
        cleaned = clean_ranges(ranges, lidar.range_min_m, world.sensor.range_m)
        views.append(ScanView(pose, lidar.angles, ranges, cleaned, lidar.range_min_m, robot,
                              config))
    return views


def blocked_by_brute_force(segment, problem):
    """Return whether a sample comes closer to a return than the radius or than the start does."""
    samples = np.vstack([line_samples(a, b, problem.grid.resolution)
                         for a, b in zip(segment[:-1], segment[1:])])
    if len(problem.hits) == 0:
        return False
    d = np.linalg.norm(samples[:, None, :] - problem.hits[None, :, :], axis=-1).min(axis=1)
    return bool(np.any(d < min(problem.robot_radius_m, d[0] - problem.grid.resolution / 2)))


@pytest.mark.parametrize('name', ['two_walls', 'house'])
def test_scan_view_answers_as_the_local_problem(name):
    """Blocked as the brute-force rule says; never 'not reachable' where the problem says so."""
    world = load_world(name)
    rng = np.random.default_rng(7)
    blocked = reachable = skipped = 0
    for view in scan_views(world, 12, seed=3):
        problem = view.problem
        np.testing.assert_allclose(view.hits, problem.hits)
        assert view.clearance() == pytest.approx(
            np.linalg.norm(problem.hits - view.robot_xy, axis=1).min(initial=np.inf)
            - world.robot_radius_m)
        for _ in range(20):
            segment = view.robot_xy + np.cumsum(rng.normal(0.0, 0.4, (4, 2)), axis=0)
            segment = np.vstack([view.robot_xy, segment])
            assert view.blocks(segment) == blocked_by_brute_force(segment, problem)
            blocked += view.blocks(segment)
        offsets = rng.uniform(-1.0, 1.0, (200, 2)) * world.sensor.range_m * 1.1
        points = view.robot_xy + offsets
        truth = problem.is_reachable(points)
        guess = np.array([view.may_be_reachable(p) for p in points])
        assert not np.any(truth & ~guess)
        reachable += int(truth.sum())
        skipped += int((~guess).sum())
    # Both answers occur, and the cheap test spares the build for most unreachable points.
    assert 0 < blocked < 240 and reachable > 50
    assert skipped > 0.5 * (12 * 200 - reachable)


def boxed_goal(gap_m=None):
    """
    Return a 5 m x 5 m world whose goal (3, 3) sits in a closed box of 1.2 m.

    With ``gap_m`` the box's top wall has a gap of that width (wall surface to surface).
    """
    x0, x1, y = 2.4, 3.6, 3.6
    top = [[x0, y, x1, y]] if gap_m is None else \
        [[x0, y, 3.0 - gap_m / 2 - 0.05, y], [3.0 + gap_m / 2 + 0.05, y, x1, y]]
    walls = [[x0, x0, x1, x0], [x1, x0, x1, y], [x0, y, x0, x0]] + top
    world = load_world('two_walls')
    return World(name='boxed_goal', bounds=(0.0, 0.0, 5.0, 5.0), wall_thickness_m=0.1,
                 walls=tuple(map(tuple, walls)), robot_radius_m=0.2, start=(1.0, 1.0, 0.8),
                 goal=(3.0, 3.0), sensor=world.sensor, rooms=())


def test_a_boxed_goal_is_found_unreachable_and_the_robot_stops():
    """Four walls round the goal: UNREACHABLE (enclosed) once it has seen them, then zero twist."""
    world = boxed_goal()
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    physics, steps = drive(world, navigator, max_s=60.0)
    assert navigator.state is PlannerState.UNREACHABLE and physics.contacts == 0
    assert 'enclosed by sensed walls' in navigator.message
    assert len(steps) < 400  # 40 s simulated; about 240 scans here
    end = steps[-1]
    assert end.attempt_ended and end.command == (0.0, 0.0)
    assert end.statuses[-1].state is PlannerState.UNREACHABLE
    # Afterwards it answers every scan with a zero twist and stays UNREACHABLE.
    lidar = lidar_of(world, physics)
    for k in range(3):
        later = navigator.step(physics.time_s + 0.1 * (k + 1), physics.pose, lidar.angles,
                               lidar.scan(physics.pose), lidar.range_min_m)
        assert later.accepted and later.command == (0.0, 0.0)
    assert navigator.state is PlannerState.UNREACHABLE


@pytest.mark.parametrize('door', [0.58, 0.54])
def test_a_way_narrower_than_the_wall_margin_is_taken_at_the_hard_margin(door):
    """
    The boxed goal's only door is under 2 (r + wall margin) and over 2 (r + hard).

    2 (r + wall margin) = 0.60 m; 2 (r + hard margin) = 0.52 m, exceeded by a cell of the 5 cm
    grid (0.58 m) or by 2 cm, less than half a cell (0.54 m): that band of clearance may hold no
    cell centre, and shows only as cells judged across (NearPoints.covering).

    The margin is a cost: the robot goes in at the hard margin, without a contact, and says so.
    With the hard margin raised to the wall margin the door stays shut to it.
    """
    world = boxed_goal(door)
    config = NavigatorConfig(attempts=1)
    radius = world.robot_radius_m
    assert 2 * (radius + config.hard_margin_m) + 0.015 < door < 2 * (radius + WALL_MARGIN_M)
    navigator = Navigator(RobotModel.of(world), config)
    physics, steps = drive(world, navigator, max_s=120.0)
    assert navigator.state is PlannerState.FINISHED, navigator.message
    assert physics.contacts == 0
    assert any('a narrow way' in text for step in steps for _, text in step.logs)
    shut = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1,
                                                           hard_margin_m=WALL_MARGIN_M))
    physics, _ = drive(world, shut, max_s=120.0)
    assert shut.state is not PlannerState.FINISHED
    assert physics.contacts == 0


def room_seen_whole(fov_deg):
    """
    Return a 10 m x 10 m world split by a wall whose only door, 0.7 m, lies 4 m off the goal.

    Its 8 m sensor reaches every wall of the robot's half from the start: the beams through the
    door, seen at an angle 4.6 m away, make a wedge too thin for the disk's free space, and no
    scan of the start shows a frontier.
    """
    return World(name='room_seen_whole', bounds=(0.0, 0.0, 10.0, 10.0), wall_thickness_m=0.1,
                 walls=((0.0, 5.445, 1.947, 5.445), (2.653, 5.445, 10.0, 5.445)),
                 robot_radius_m=0.2, start=(6.445, 7.483, -2.06), goal=(7.068, 1.796),
                 sensor=Sensor(8.0, math.radians(fov_deg), 3 * fov_deg + 1), rooms=())


@pytest.mark.parametrize('fov_deg', [270, 360])
def test_a_room_seen_whole_is_left_by_its_far_door(fov_deg):
    """
    No frontier in view, even after turning: the robot gets closer to the known way on.

    Before, it declared the goal unreachable on the first scans (270 degrees, after turning).
    """
    world = room_seen_whole(fov_deg)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    physics, steps = drive(world, navigator, max_s=150.0)
    assert steps[-1].statuses[-1].state is PlannerState.FINISHED, navigator.message
    assert physics.contacts == 0
    assert any('closer to the way on' in text for step in steps for _, text in step.logs)
    # The shortest path for the disk is 10.5 m; going for the door first costs little more.
    assert path_length(navigator.path.points) <= 1.2 * shortest_path(world).length_m


def test_sparse_beams_plan_on_what_they_sweep_and_cross_a_post_field():
    """
    24 beams, 15 degrees apart: posts stand unseen between them beyond a few metres.

    The planner plans out to where the gap between two beams is the robot's diameter
    (1.53 m here, of the 3.5 m range). Planning on the whole range, every segment ran through a
    post the next scan saw: it was blocked on each scan, and the robot never left the start
    (151 local fields, then unreachable).
    """
    world = random_world(7018, 'posts', dict(range=3.5, fov_deg=360, beams=24), 0.2)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    assert navigator.robot.sensor.range_m == pytest.approx(1.528, abs=1e-3)
    physics, steps = drive(world, navigator, max_s=200.0)
    assert steps[-1].statuses[-1].state is PlannerState.FINISHED, navigator.message
    assert physics.contacts == 0
    # Here 1.07 x the shortest path.
    assert path_length(navigator.path.points) <= 1.3 * shortest_path(world).length_m


def test_a_long_range_leaves_a_corridor_by_the_gap_beside_it():
    """
    A 12 m sensor that sees the whole 10 m world, in a zig-zag of 1.2-1.4 m corridors.

    Its approach points had to be 0.25 of the usable radius away, 2.9 m: standing at the gap
    out of a corridor, it stepped 2.9 m back along it and returned, until the time ran out
    (400 s, still driving). A step of 1.2 m always counts now.
    """
    world = random_world(7043, 'zigzag', dict(range=12.0, fov_deg=360, beams=720), 0.3)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    physics, steps = drive(world, navigator, max_s=400.0)
    assert steps[-1].statuses[-1].state is PlannerState.FINISHED, navigator.message
    assert physics.contacts == 0
    # Here 1.17 x the shortest path.
    assert path_length(navigator.path.points) <= 1.4 * shortest_path(world).length_m


def test_goal_enclosed_closes_gaps_narrower_than_the_robot_only():
    """On the fully sensed box: closed; a gap of 2 r stays open, one of r does not."""
    def sensed_box(gap_m):
        world = boxed_goal(gap_m)
        sensed = SensedMap.covering(world.bounds)
        lidar = Lidar(world.sensor, WallGeometry.of(world.segments(), world.wall_thickness_m / 2))
        for x in np.arange(0.5, 5.0, 0.5):  # scans from a lattice of poses round the box
            for y in np.arange(0.5, 5.0, 0.5):
                if world.clearance(np.array([[x, y]]))[0] > 0.25 and not (
                        2.4 < x < 3.6 and 2.4 < y < 3.6):
                    ranges = lidar.scan((x, y, 0.0))
                    sensed.add_scan((x, y), lidar.angles, ranges, world.sensor.range_m)
        return world, sensed

    for gap, closed in ((None, True), (0.4, False), (0.2, True)):
        world, sensed = sensed_box(gap)
        assert goal_enclosed(sensed, world.start[:2], world.goal, world.robot_radius_m,
                             world.wall_thickness_m) is closed, gap
        # Scans with 5 cm of range noise put returns up to that much nearer: the half-width gap
        # may be wider than it looks, the closed box is closed still.
        assert goal_enclosed(sensed, world.start[:2], world.goal, world.robot_radius_m,
                             world.wall_thickness_m, 0.05) is (gap is None), gap
    # On an empty map nothing is enclosed, and the outer walls' thickness alone closes nothing.
    empty = SensedMap.covering(world.bounds)
    assert not goal_enclosed(empty, (1.0, 1.0), (4.6, 4.6), 0.2, 0.1)


@pytest.mark.parametrize('kind, seed, ratio', [('gaps', 1, 1.2), ('rooms', 1, 1.35),
                                               ('trap', 2, 2.0)])
def test_a_goal_behind_a_detour_is_not_declared_unreachable(kind, seed, ratio):
    """Worlds whose goal needs a detour: the goal, never UNREACHABLE on the way, not long."""
    world = random_world(seed, kind)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    physics, steps = drive(world, navigator, max_s=150.0)
    assert steps[-1].statuses[-1].state is PlannerState.FINISHED
    assert physics.contacts == 0
    # Here 1.10, 1.20 and 1.96 x the shortest path. The trap's figure rides on the q_p GAs'
    # draws: over their seeds 0-4 it drove 1.75-1.94 x before they bred over arrays, 1.95-1.97
    # x since (the same operators, other random numbers; the suite's mean did not move).
    assert path_length(navigator.path.points) <= ratio * shortest_path(world).length_m


def test_a_way_on_grown_dearer_is_replanned_before_q_p():
    """
    A U trap: replanned once the way on grows dearer, and driven shorter than without that cue.

    trap_r22_fov270_9 of the backslide suite faces the start: the robot replans as soon as the
    walls it sees make the known way on from q_p dearer by replan_dearer_m, and drives less than
    it does when that cue is off (only q_p reached, a blocked segment). The receding horizon
    is off, as it would replan before the cue.
    """
    world = backslide_suite(10, 0)[9]
    assert world.name == 'trap_r22_fov270_9'
    driven = {}
    for dearer_m in (1000.0, NavigatorConfig().replan_dearer_m):
        navigator = Navigator(RobotModel.of(world), NavigatorConfig(
            attempts=1, replan_dearer_m=dearer_m, replan_horizon=0.0))
        physics, steps = drive(world, navigator, max_s=200.0)
        assert steps[-1].statuses[-1].state is PlannerState.FINISHED and physics.contacts == 0
        replans = [text for s in steps for _, text in s.logs if 'grew dearer' in text]
        assert bool(replans) == (dearer_m < 1000.0)
        driven[dearer_m] = path_length(navigator.path.points)
    # Here 14.56 m with the cue off, 10.67 m with it (the shortest path is 8.36 m).
    assert driven[NavigatorConfig().replan_dearer_m] < driven[1000.0] - 2.0


def stretches_between_plans(world, config: NavigatorConfig) -> tuple[list[float], float]:
    """
    Drive attempt 1; return the distances driven between plans, and the whole length.

    A plan is any scan that chose a q_p, whether its segment was taken or kept. The last
    stretch, on from the last plan (to the goal), is left out.
    """
    navigator = Navigator(RobotModel.of(world), config)
    physics, lidar = world_physics(world)
    poses = []
    steps = drive_attempt(navigator, physics, lidar, 300.0,
                          lambda pose, ranges, stamp_s: poses.append(pose[:2].copy())).steps
    assert navigator.state is PlannerState.FINISHED and physics.contacts == 0
    starts = [k for k, step in enumerate(steps) if step.plans]
    return ([path_length(np.array(poses[a:b + 1])) for a, b in zip(starts, starts[1:])],
            path_length(navigator.path.points))


def test_a_segment_is_planned_again_once_a_horizon_of_it_is_driven():
    """
    The receding horizon: no stretch between plans longer than two, and a shorter attempt.

    zigzag_r26_fov360_16 of the backslide suite: three long walls to round in turn. Driven to
    their ends, the segments that round a wall seen in part end beside it and the next ones run
    along it; planned again every horizon, the way bends towards the wall's end as it comes into
    view.
    """
    world = backslide_suite(17, 0)[16]
    assert world.name == 'zigzag_r26_fov360_16'
    horizon_m = NavigatorConfig().replan_horizon * world.sensor.range_m
    slack_m = 0.15  # what the robot drives in a scan or two, off the segment's own length
    paper, paper_m = stretches_between_plans(world, NavigatorConfig(attempts=1,
                                                                    replan_horizon=0.0))
    receding, receding_m = stretches_between_plans(world, NavigatorConfig(attempts=1))
    # A segment with less than a horizon left after one is driven to its end.
    assert max(paper) > 2.0 * horizon_m + slack_m
    assert max(receding) <= 2.0 * horizon_m + slack_m
    # Here 29.99 m at horizon 0, 27.. m at the default (the shortest path is 23.54 m).
    assert receding_m < paper_m - 1.0


def test_a_plan_on_the_horizon_that_finds_no_way_on_keeps_the_segment():
    """
    Boxed in (a scan with no free frontier): on the horizon the segment is kept, else it ends.

    Planned at q_p, a full-circle sensor that sees no way on ends the attempt UNREACHABLE; the
    same scan on the receding horizon keeps the segment being driven, and its field does not
    count towards the limit of local fields.
    """
    sensor = load_world('two_walls').sensor
    robot = RobotModel(0.2, sensor, (-10.0, -10.0, 10.0, 10.0), 0.1, (5.0, 0.0))
    box = WallGeometry.of(np.array([[-0.8, -0.8, 0.8, -0.8], [0.8, -0.8, 0.8, 0.8],
                                    [0.8, 0.8, -0.8, 0.8], [-0.8, 0.8, -0.8, -0.8]]), 0.05)
    angles = np.arange(sensor.beams) * sensor.fov_rad / sensor.beams
    ranges = cast_rays(np.zeros(2), angles, box, sensor.range_m)
    pose, goal = (0.0, 0.0, 0.0), np.array([5.0, 0.0])
    outcomes = {}
    for horizon in (False, True):
        explorer = Explorer(robot, PlannerConfig(), 0.05, 100)
        view = ScanView(pose, angles, ranges, clean_ranges(ranges, 0.0, sensor.range_m), 0.0,
                        robot, PlannerConfig(), known_hits=np.zeros((0, 2)))
        outcomes[horizon] = explorer.plan(view, pose, goal, 'test', horizon=horizon).outcome
        assert explorer.horizon_fields == (explorer.local_fields if horizon else 0)
    assert outcomes == {False: Outcome.UNREACHABLE, True: Outcome.KEEP}


def test_a_plan_on_the_horizon_switches_ways_only_where_it_saves_the_margin():
    """
    On the horizon, a q_p round the other end of a wall replaces the segment's only for a saving.

    A wall ahead between the robot and the goal, seen in its middle. Kept is the segment's q_p:
    its mirror image round the other end (a switch that eq. 5 scores about the same: kept), a
    point a metre back from it (a switch the new q_p saves about a metre on: taken, unless the
    margin is larger still), or a point a metre back from the new q_p (the same way, bent:
    taken for any saving). Back to a way it switched from before, a switch needs the larger
    back margin.
    """
    sensor = load_world('two_walls').sensor
    robot = RobotModel(0.2, sensor, (0.0, 0.0, 10.0, 10.0), 0.1, (5.0, 8.0))
    wall = WallGeometry.of(np.array([[3.0, 4.0, 8.0, 4.0]]), 0.05)
    angles = np.arange(sensor.beams) * sensor.fov_rad / sensor.beams
    pose, goal = (5.0, 3.0, math.pi / 2), np.array(robot.goal)
    ranges = cast_rays(np.array(pose[:2]), pose[2] + angles, wall, sensor.range_m)
    visited = np.array([[5.0, 2.0]])

    def plan_on_horizon(kept_xy, keep_m=NavigatorConfig().replan_switch_margin_m, left=(),
                        back_m=NavigatorConfig().replan_back_margin_m):
        explorer = Explorer(robot, PlannerConfig(), 0.05, 100, switch_margin_m=keep_m,
                            back_margin_m=back_m)
        explorer.projected, explorer.visited = [np.array(kept_xy)], list(visited)
        explorer.ways_left = [np.array(xy) for xy in left]
        view = ScanView(pose, angles, ranges, clean_ranges(ranges, 0.0, sensor.range_m), 0.0,
                        robot, PlannerConfig(), known_hits=np.zeros((0, 2)))
        decision = explorer.plan(view, pose, goal, 'test', horizon=True)
        assert decision.plan.projected.method is ProjectionMethod.GA  # round the wall's end
        saving = explorer.horizon_saving(view, goal, visited, decision.plan, kept_xy)
        return decision.outcome, saving

    explorer = Explorer(robot, PlannerConfig(), 0.05, 100)
    view = ScanView(pose, angles, ranges, clean_ranges(ranges, 0.0, sensor.range_m), 0.0,
                    robot, PlannerConfig(), known_hits=np.zeros((0, 2)))
    explorer.visited = list(visited)
    q_p = explorer.plan(view, pose, goal, 'test').plan.projected.xy
    mirror = (2.0 * pose[0] - q_p[0], q_p[1])
    outcome, saving = plan_on_horizon(mirror)
    assert abs(saving) < NavigatorConfig().replan_switch_margin_m and outcome is Outcome.KEEP
    back = (mirror[0], visited[0, 1])
    outcome, saving = plan_on_horizon(back)
    assert saving > 0.5 and outcome is Outcome.SEGMENT
    assert plan_on_horizon(back, keep_m=saving + 0.1)[0] is Outcome.KEEP
    assert plan_on_horizon((q_p[0], visited[0, 1]), keep_m=10.0)[0] is Outcome.SEGMENT
    # Back to a way the horizon switched from before: only for a saving over the back margin.
    assert plan_on_horizon(back, left=[q_p], back_m=saving + 0.1)[0] is Outcome.KEEP
    assert plan_on_horizon(back, left=[q_p], back_m=saving - 0.1)[0] is Outcome.SEGMENT
    assert plan_on_horizon(back, left=[mirror], back_m=saving + 0.1)[0] is Outcome.SEGMENT


def test_on_reaching_q_p_a_detour_turns_back_only_where_it_saves_the_margin():
    """
    On reaching q_p, a detour behind the way just driven is taken only for a saving.

    A wall ahead between the robot and the goal, its left end in view, its right end not. The
    segment just driven ran to the right, ending here: the q_p round the left end turns back,
    and is kept where it saves more than the margin over the best q_p ahead (towards the right
    end; here it saves about 1.4 m), but not with a larger margin. Driven to the left, the left
    end is ahead: kept for any margin.
    """
    sensor = load_world('two_walls').sensor
    robot = RobotModel(0.2, sensor, (0.0, 0.0, 10.0, 10.0), 0.1, (5.0, 8.0))
    wall = WallGeometry.of(np.array([[4.4, 4.0, 6.8, 4.0]]), 0.05)  # its left end in view
    angles = np.arange(sensor.beams) * sensor.fov_rad / sensor.beams
    pose, goal = (5.2, 3.0, math.pi / 2), np.array(robot.goal)
    ranges = cast_rays(np.array(pose[:2]), pose[2] + angles, wall, sensor.range_m)

    def plan_on_reaching(planned_from, keep_m=NavigatorConfig().replan_switch_margin_m):
        explorer = Explorer(robot, PlannerConfig(), 0.05, 100, switch_margin_m=keep_m)
        explorer.projected, explorer.visited = [np.array(pose[:2])], [np.array(planned_from)]
        view = ScanView(pose, angles, ranges, clean_ranges(ranges, 0.0, sensor.range_m), 0.0,
                        robot, PlannerConfig(), known_hits=np.zeros((0, 2)))
        decision = explorer.plan(view, pose, goal, 'test', reached=True)
        assert decision.outcome is Outcome.SEGMENT
        return decision.plan.projected.xy[0], len(decision.plans)

    x, plans = plan_on_reaching((4.2, 3.0))  # driven to the right: left is behind
    assert x < pose[0] and plans == 1  # it saves more than the margin: taken
    x, plans = plan_on_reaching((4.2, 3.0), keep_m=10.0)
    assert x > pose[0] and plans == 2  # planned again ahead, towards the right end
    x, plans = plan_on_reaching((6.2, 3.0), keep_m=10.0)  # driven to the left: left is ahead
    assert x < pose[0] and plans == 1


def wall_hits(x0, x1, y=5.0):
    """Return returns every 5 cm along a wall at ``y`` from x0 to x1 [m]."""
    xs = np.arange(x0, x1 + 1e-9, 0.05)
    return np.column_stack([xs, np.full_like(xs, y)])


@pytest.mark.parametrize('seen_later, off', [
    ((3.0, 9.5), True),  # it runs on past q_p's end: the left end is the better way now
    ((0.0, 8.5), False),  # longer on both sides, the left one closed: q_p is still the way
])
def test_q_p_off_the_known_way_only_when_another_way_is_better(seen_later, off):
    """
    The dearer cue needs both: q_p's way on grown, and a better known way than through q_p.

    q_p (7.5, 4.5) was chosen to round a wall seen from x = 3 to 7 m at its right end. Seen
    later, the wall runs on to x = 9.5 m: the way on from q_p grows and the way round the left
    end is now shorter (off the known way). Or it runs on to 8.5 m and all the way to the left
    boundary: the way on from q_p grows as much, but q_p is still on the only way (kept).
    """
    world = World(name='one_wall', bounds=(0.0, 0.0, 10.0, 10.0), wall_thickness_m=0.1,
                  walls=(), robot_radius_m=0.2, start=(5.0, 2.0, 0.0), goal=(5.0, 8.0),
                  sensor=load_world('two_walls').sensor)
    robot = RobotModel.of(world)
    explorer = Explorer(robot, PlannerConfig(), 0.05, 100)
    goal, q_p = np.array(world.goal), np.array([7.5, 4.5])

    def view(hits):
        return SimpleNamespace(known_hits=np.zeros((0, 2)), hits=hits,
                               robot_xy=np.array([5.0, 2.5]))

    chosen_m = float(explorer.known_costs(view(wall_hits(3.0, 7.0)), goal, q_p)[0])
    explorer.way_on = (q_p, chosen_m)
    later = view(wall_hits(*seen_later))
    grown_m = float(explorer.known_costs(later, goal, q_p)[0]) - chosen_m
    assert grown_m > DEARER_M  # the way on from q_p grew in both cases
    assert explorer.off_the_known_way(later, goal, DEARER_M) is off


# --- routes from attempt 2 on: the clearance check, the known way, bets and their budget ------

def second_attempt(world, navigator, physics, route, max_s=150.0):
    """Reset the world, begin the next attempt with ``route``, drive it; return the steps."""
    physics.reset()
    navigator.wait_for_route(navigator.last_stamp_s)
    navigator.begin_attempt(route, navigator.last_stamp_s)
    physics, steps = drive(world, navigator, physics, max_s=physics.time_s + max_s)
    return physics, steps


def first_attempt(world, **config):
    """Return a navigator and the physics after attempt 1 of ``world`` (3 attempts)."""
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=3, **config))
    physics, _ = drive(world, navigator)
    assert navigator.state is PlannerState.GOAL_REACHED
    return navigator, physics


def test_a_route_through_a_seen_wall_is_refused_loudly_and_the_known_way_taken():
    """The straight line through both walls, offered after attempt 1: refused, said, not lost."""
    world = load_world('two_walls')
    navigator, physics = first_attempt(world)
    first = navigator.path.length_m
    physics, steps = second_attempt(world, navigator, physics,
                                    np.array([world.start[:2], world.goal]))
    assert navigator.state is PlannerState.GOAL_REACHED and physics.contacts == 0
    errors = [text for step in steps for level, text in step.logs if level == 'error']
    assert any('refused' in text for text in errors)
    end = steps[-1].statuses[-1]
    assert end.routes_refused == 1 and end.route_kind == 'proven' and end.bets == 0
    assert navigator.path.length_m <= 1.01 * first  # the known way is never longer


def test_after_a_restart_the_proven_path_alone_leads_to_the_goal():
    """A new navigator (empty map) given attempt 1's path: it drives it, nothing else."""
    world = load_world('two_walls')
    navigator, _ = first_attempt(world)
    proven = navigator.path.points
    restarted = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2))
    assert restarted.add_proven_path(proven)
    restarted.attempt = 1
    physics, steps = second_attempt(world, restarted, PhysicsWorld(world, PHYSICS_DT_S), None)
    assert restarted.state is PlannerState.FINISHED and physics.contacts == 0
    assert restarted.local_fields == 0  # no exploring: the known way
    assert path_length(restarted.path.points) == pytest.approx(path_length(proven), rel=0.03)


def test_a_planner_started_mid_run_takes_the_known_way_once_it_hears_of_it():
    """
    As a planner restarted in attempt 2: the proven path arrives after a few scans explored.

    The node starts its navigator before the optimiser's latched proven path reaches it; from
    then on the attempt follows the known way (the explore budget's promise), where it explored
    on to the end before (kill_bench, a kill 5 s into attempt 2 of two_walls: attempt 2 16.99 m
    then, 14.54 m now, attempt 1 15.63 m).
    """
    world = load_world('two_walls')
    navigator, _ = first_attempt(world)
    proven = navigator.path.points
    restarted = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2))
    restarted.attempt = 2  # first_attempt 2: numbering only, the attempt begun explores
    physics, lidar = world_physics(world)
    drive_attempt(restarted, physics, lidar, 3.0)  # the first scans, before the proven path
    assert restarted.local_fields >= 1 and restarted.route is None
    fields = restarted.local_fields
    assert restarted.add_proven_path(proven)
    physics, steps = drive(world, restarted, physics)
    assert restarted.state is PlannerState.FINISHED and physics.contacts == 0
    assert any('the known way' in text for step in steps for _, text in step.logs)
    assert restarted.local_fields == fields
    assert restarted.path.length_m <= 1.05 * path_length(proven)


def bet_world():
    """Return a world with a wall across it and a door at the top: below it stays unseen."""
    return World(name='door_high', bounds=(0.0, 0.0, 10.0, 16.0), wall_thickness_m=0.1,
                 walls=((5.0, 0.0, 5.0, 14.0),), robot_radius_m=0.2,
                 start=(1.5, 3.0, 0.0), goal=(8.5, 3.0),
                 sensor=load_world('two_walls').sensor)


BET = np.array([[1.5, 3.0], [4.0, 1.0], [6.0, 1.0], [8.5, 3.0]])  # through the unseen wall


def door_path(world):
    """Return a collision-free path (every ~5 cm) from start to goal through the far door."""
    corners = np.array([world.start[:2], [5.0, 15.0], world.goal])
    return np.vstack([np.linspace(a, b, int(np.linalg.norm(b - a) / 0.05), endpoint=False)
                      for a, b in zip(corners[:-1], corners[1:])] + [corners[-1:]])


@pytest.mark.parametrize('mode', [Mode.EXPLORE, Mode.CONSERVATIVE])
def test_a_bet_below_the_door_is_blocked_and_the_known_way_taken(mode):
    """The door path proven, nothing sensed: a short bet below, blocked, given up in budget."""
    world = bet_world()
    proven = door_path(world)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=2, route_mode=mode))
    assert navigator.add_proven_path(proven)
    navigator.attempt = 1
    physics, steps = second_attempt(world, navigator, PhysicsWorld(world, PHYSICS_DT_S), BET)
    assert navigator.state is PlannerState.FINISHED and physics.contacts == 0
    end = steps[-1].statuses[-2]  # the goal, before FINISHED
    best = path_length(proven)
    if mode is Mode.CONSERVATIVE:  # a route over unseen space is no route for it
        assert end.routes_refused == 1 and end.bets == 0
        assert navigator.path.length_m <= 1.01 * best
    else:
        assert end.routes_refused == 0 and end.bets >= 1
        assert end.bets_abandoned == 1 and len(end.abandoned_at) == 1
        assert end.abandoned_at[0][0] < 5.0  # before the wall
        assert navigator.path.length_m <= (1.0 + navigator.config.explore_budget) * best


def follower_with_a_bet(world, proven):
    """Return a route follower on an empty map that has taken up BET, ``proven`` known."""
    paths = ProvenPaths()
    paths.add(proven)
    follower = RouteFollower(SensedMap.for_world(world), Clearance(world.robot_radius_m),
                             paths, world.goal, Mode.EXPLORE, 0.25, 3, ALIGN_RAD)
    follower.offer(BET)
    follower.begin(world.start[:2], [world.start[:2]])
    return follower


def test_a_bet_is_given_up_once_the_way_back_and_on_exceeds_the_budget():
    """Best 25 m, budget 25 %: 3.2 m out and the same back is too much, 0.2 m is not."""
    world = bet_world()
    proven = np.array([world.start[:2], [5.0, 15.0], world.goal])  # 25 m, by the door
    follower = follower_with_a_bet(world, proven)
    assert follower.record.kind is RouteKind.BET and follower.record.bets == 1
    best = follower.proven.best_length_m
    here = BET[1]  # 3.2 m along the bet; the way back is the bet back to the start
    driven = np.array([world.start[:2], here])
    back_and_on = path_length(np.array([here, world.start[:2]])) + best
    slack = follower.budget_slack_m
    assert path_length(driven) + back_and_on + slack > 1.25 * best  # so it must be given up
    way = follower.budget_exceeded(here, path_length(driven), driven, stamp_s=0.0)
    assert way is not None and path_length(way) == pytest.approx(back_and_on, rel=0.02)
    # Checked again only after BUDGET_CHECK_S, and not while the sum stays within it.
    assert follower.budget_exceeded(here, 0.0, driven, stamp_s=0.1) is None
    near = world.start[:2] + np.array([0.2, 0.0])
    assert follower.budget_exceeded(near, 0.2, np.array([world.start[:2], near]),
                                    stamp_s=10.0) is None
    logs = follower.abandon(here, way)
    assert follower.record.bets_abandoned == 1 and follower.record.abandoned_at == [
        (here[0], here[1])]
    assert follower.record.kind is RouteKind.PROVEN and logs


def test_a_bet_that_passes_the_check_is_judged_at_the_check_margin():
    """A wall cell the bet passes between the check and the hard margin: it is still worth it."""
    world = bet_world()
    clearance = Clearance(world.robot_radius_m)
    at_check = replace(clearance, hard_margin_m=clearance.check_margin_m)
    centres = SensedMap.for_world(world).grid.centres().reshape(-1, 2)
    a, b = BET[0], BET[1]  # the first leg, a slant
    t = (centres - a) @ (b - a) / np.dot(b - a, b - a)
    near = np.flatnonzero((t > 0.3) & (t < 0.7) & (np.hypot(
        *(centres - (a + t[:, None] * (b - a))).T) < 0.4))

    def with_wall_at(k):
        sensed = SensedMap.for_world(world)
        cell = sensed.grid.cell_of(centres[k])
        sensed.state[cell[0], cell[1]] = 2  # occupied
        return sensed

    def forbidden_m(sensed, margins):
        return route_model(sensed, margins, Mode.EXPLORE, BET[0], BET[-1]).figures(
            BET)['forbidden_m']

    sensed = next(m for m in map(with_wall_at, near)
                  if forbidden_m(m, clearance) > 0.0 and forbidden_m(m, at_check) == 0.0
                  and not refusal(BET, BET[0], m, clearance, Mode.EXPLORE))
    paths = ProvenPaths()
    paths.add(np.array([world.start[:2], [5.0, 15.0], world.goal]))  # 25 m, by the door
    follower = RouteFollower(sensed, clearance, paths, world.goal, Mode.EXPLORE, 0.25, 3,
                             ALIGN_RAD)
    follower.offer(BET)
    logs = follower.begin(world.start[:2], [world.start[:2]])
    assert follower.record.refused == 0 and follower.record.kind is RouteKind.BET, logs


def test_after_a_bet_given_up_the_next_attempts_keep_to_the_known_way():
    """A bet lost in an earlier attempt: the same offer is declined, replans take no bet."""
    world = bet_world()
    proven = np.array([world.start[:2], [5.0, 15.0], world.goal])
    paths = ProvenPaths()
    paths.add(proven)
    for lost, kind in ((0, RouteKind.BET), (1, RouteKind.PROVEN)):
        follower = RouteFollower(SensedMap.for_world(world), Clearance(world.robot_radius_m),
                                 paths, world.goal, Mode.EXPLORE, 0.25, 3, ALIGN_RAD,
                                 bets_lost_before=lost)
        follower.offer(BET)
        logs = follower.begin(world.start[:2], [world.start[:2]])
        assert follower.record.kind is kind and follower.record.bets == (lost == 0)
        if lost:
            assert any('were given up' in text for _, text in logs)
            follower.replan(world.start[:2], 0.0, [world.start[:2]], 'stuck')
            assert follower.record.bets == 0 and follower.record.kind is RouteKind.PROVEN


def mark_wall(sensed: SensedMap, pose, bearing_deg: float, distance_m: float, cells: int):
    """Mark ``cells`` occupied cells across the bearing at distance_m (a short wall facing)."""
    bearing = math.radians(bearing_deg)
    centre = np.array(pose[:2]) + distance_m * np.array([math.cos(bearing), math.sin(bearing)])
    centre = sensed.grid.centre_of(sensed.grid.cell_of(centre))  # steps of a cell: one each
    across = np.array([-math.sin(bearing), math.cos(bearing)])
    for k in np.arange(cells) - (cells - 1) / 2:
        cell = sensed.grid.cell_of(centre + k * sensed.grid.resolution * across)
        sensed.state[cell[0], cell[1]] = 2  # occupied


def test_a_known_wall_at_the_edge_of_a_narrow_view_does_not_call_for_a_return():
    """A wall 0.36 m off, 89 degrees to the side of a 180 degree sensor: no beam need hit it."""
    world = load_world('house')  # 180 degrees, 3 m
    robot = RobotModel(world.robot_radius_m, world.sensor, (0.0, 0.0, 20.0, 20.0), 0.1,
                       (15.0, 15.0))  # outer walls out of range
    pose = (10.0, 10.0, 0.0)
    angles = np.linspace(-math.pi / 2, math.pi / 2, world.sensor.beams) + pose[2]
    assert expected_return(robot, pose, angles, SensedMap.covering(robot.bounds)) == math.inf
    for bearing_deg, expected in ((89.0, math.inf), (60.0, 0.36)):
        sensed = SensedMap.covering(robot.bounds)
        mark_wall(sensed, pose, bearing_deg, 0.36, MIN_EXPECTED_CELLS + 2)
        assert expected_return(robot, pose, angles, sensed) == pytest.approx(expected, abs=0.04)


def test_a_few_noisy_cells_before_a_wall_out_of_range_do_not_call_for_a_return():
    """Two cells 1.40 m off with a 1.5 m range (5 cm noise marks such): no refusal, no lock."""
    world = load_world('two_walls')  # 360 degrees, 1.5 m
    robot = RobotModel(world.robot_radius_m, world.sensor, (0.0, 0.0, 20.0, 20.0), 0.1,
                       (15.0, 15.0))
    pose = (10.0, 10.0, 0.0)
    angles = np.linspace(-math.pi, math.pi, world.sensor.beams, endpoint=False)
    sensed = SensedMap.covering(robot.bounds)
    for bearing_deg in (0.0, 6.0):
        mark_wall(sensed, pose, bearing_deg, 1.40, 1)
    assert expected_return(robot, pose, angles, sensed) == math.inf
    mark_wall(sensed, pose, 90.0, 1.30, MIN_EXPECTED_CELLS)  # a wall of them: expected
    assert expected_return(robot, pose, angles, sensed) == pytest.approx(1.30, abs=0.04)


def test_a_known_wall_between_sparse_beams_does_not_call_for_a_return():
    """
    24 beams, 15 degrees apart: a wall 1.2 m off between two of them need not be hit.

    A silent scan there was refused as a sensor fault, and the robot stopped (INVALID_INPUT).
    A wall that crosses five beams calls for a return.
    """
    sensor = Sensor(3.5, 2.0 * math.pi, 24)
    robot = RobotModel(0.2, sensor, (0.0, 0.0, 20.0, 20.0), 0.1, (15.0, 15.0))
    pose = (10.0, 10.0, 0.0)
    angles = np.linspace(-math.pi, math.pi, sensor.beams, endpoint=False)
    for bearing_deg, cells, expected in ((7.5, MIN_EXPECTED_CELLS + 1, math.inf),
                                         (15.0, 41, 1.2)):
        sensed = SensedMap.covering(robot.bounds)
        mark_wall(sensed, pose, bearing_deg, 1.2, cells)
        assert expected_return(robot, pose, angles, sensed) == pytest.approx(expected, abs=0.04)
