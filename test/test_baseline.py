"""The optimistic replanner driven by the physics world and its lidar, as the bench drives it."""

import itertools
import math

import numpy as np
import pytest

from ehpf_ros.evaluation.baseline import OptimisticReplanner
from ehpf_ros.evaluation.offline import drive_attempt, PHYSICS_DT_S, world_physics
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.learning.clearance import HARD_MARGIN_M, ROUTE_MARGIN_M
from ehpf_ros.planning.local_planner import RESOLUTION_M
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.sim.physics import Lidar, PhysicsWorld
from ehpf_ros.world.model import load_world, path_length, World

# [m] beyond the radius, the farthest a path keeps off a wall it prefers to keep off: the route
# margin, measured from an occupied cell's centre, which may lie half a cell diagonal off.
KEPT_M = ROUTE_MARGIN_M + RESOLUTION_M * math.sqrt(0.5)


def drive(world, max_s=150.0):
    """Run scan -> step -> command -> physics until the attempt ends; return all three."""
    physics, lidar = world_physics(world)
    planner = OptimisticReplanner(RobotModel.of(world))
    return planner, physics, drive_attempt(planner, physics, lidar, max_s).steps


def crossing(p, q, wall) -> np.ndarray | None:
    """Return where the segment p -> q crosses a wall's centre line, None if it does not."""
    a, b = np.array(wall[:2]), np.array(wall[2:])
    t, s = np.linalg.solve(np.column_stack([q - p, a - b]), a - p)
    return p + t * (q - p) if 0.0 <= t <= 1.0 and 0.0 <= s <= 1.0 else None


def bug_bound(world) -> float:
    """
    Return the length [m] of the worst wall-following way to the goal, at the clearance kept.

    Head for the goal; at each wall met, follow it to its worse end and head for the goal
    again (the Bug algorithms' way, choosing wrong every time), along the centre lines; then
    add, for each wall end rounded, half a turn at the distance the robot keeps from the
    centre line (radius, half the thickness, the margin kept). A sensor-based planner that
    takes the wrong end of every wall, but never turns back along one, stays within it.
    """
    goal = np.asarray(world.goal, dtype=float)
    worst = 0.0
    for ends in itertools.product((0, 1), repeat=len(world.walls)):
        here, length = np.asarray(world.start[:2], dtype=float), 0.0
        for wall, end in zip(world.walls, ends):
            met = crossing(here, goal, wall)
            assert met is not None, 'the way to the goal meets every wall in turn'
            corner = np.array(wall[2 * end:2 * end + 2])
            length += np.linalg.norm(met - here) + np.linalg.norm(corner - met)
            here = corner
        worst = max(worst, length + np.linalg.norm(goal - here))
    offset = world.robot_radius_m + world.wall_thickness_m / 2 + KEPT_M
    return worst + len(world.walls) * math.pi * offset


def test_two_walls_reaches_the_goal_without_contact_within_the_wall_following_bound():
    """two_walls: the goal, no contact, within the worst Bug-style way (17.6 m; 12.12 exact)."""
    world = load_world('two_walls')
    planner, physics, _ = drive(world)
    assert planner.state is PlannerState.GOAL_REACHED
    assert physics.contacts == 0
    assert min_clearance(world, planner.path.points) > 0.0
    assert planner.tight_plans == 0  # both ways round each wall keep the hard margin
    assert shortest_path(world).length_m < planner.path.length_m <= bug_bound(world)


def wall_ahead() -> World:
    """
    Return a 6 m x 4 m world with a wall across the way from the top, open 1.15 m below it.

    Start and goal lie 2 m either side of the wall, 0.6 m above its end: from the start the
    wall is out of the sensor's 1.5 m range, so the first path runs straight through it.
    """
    return World(name='wall_ahead', bounds=(0.0, 0.0, 6.0, 4.0), wall_thickness_m=0.1,
                 walls=((3.0, 1.2, 3.0, 4.0),), robot_radius_m=0.2, start=(1.0, 1.8, 0.0),
                 goal=(5.0, 1.8), sensor=load_world('two_walls').sensor, rooms=())


def test_a_wall_that_appears_on_the_path_is_replanned_around():
    """The first path crosses the unseen wall; once seen, the robot goes round below it."""
    world = wall_ahead()
    planner, physics, steps = drive(world, max_s=60.0)
    paths = [s.segment for s in steps if s.segment is not None]
    assert crossing(paths[0][0], paths[0][-1], world.walls[0]) is not None
    assert len(paths[0]) == 2  # nothing seen between start and goal: the straight line
    reasons = [text for s in steps for _, text in s.logs]
    assert any(text.startswith('a newly seen obstacle blocks the path') for text in reasons)
    assert planner.state is PlannerState.GOAL_REACHED and physics.contacts == 0
    # It passed the wall below its end (y = 1.2), not through or over it.
    path = planner.path.points
    beside = np.abs(path[:, 0] - 3.0) < world.robot_radius_m + world.wall_thickness_m / 2
    assert beside.any() and np.all(path[beside, 1] < 1.2 - world.robot_radius_m)
    # Straight on until the wall's face (x = 2.95) comes into range: 0.45 m, which the
    # way on may have to take back; then round the end at the clearance kept.
    straight_m = 2.95 - world.sensor.range_m - world.start[0]
    bound = shortest_path(world).length_m + 2 * straight_m + math.pi * KEPT_M
    assert planner.path.length_m <= bound


def boxed_goal(gap_m=None) -> World:
    """
    Return a 5 m x 5 m world whose goal (3, 3) sits in a box of 1.2 m, closed or not.

    With ``gap_m`` the box's top wall has a gap of that width (wall surface to surface).
    """
    x0, x1, y = 2.4, 3.6, 3.6
    top = [[x0, y, x1, y]] if gap_m is None else \
        [[x0, y, 3.0 - gap_m / 2 - 0.05, y], [3.0 + gap_m / 2 + 0.05, y, x1, y]]
    walls = [[x0, x0, x1, x0], [x1, x0, x1, y], [x0, y, x0, x0]] + top
    return World(name='boxed_goal', bounds=(0.0, 0.0, 5.0, 5.0), wall_thickness_m=0.1,
                 walls=tuple(map(tuple, walls)), robot_radius_m=0.2, start=(1.0, 1.0, 0.8),
                 goal=(3.0, 3.0), sensor=load_world('two_walls').sensor, rooms=())


# Closed; a gap narrower than the 0.4 m disk; one the disk fits, narrower than 2 (r + hard margin).
@pytest.mark.parametrize('gap_m', [None, 0.3, 0.5])
def test_an_enclosed_goal_ends_unreachable_and_the_robot_stops(gap_m):
    """Round the box until every side is seen, then UNREACHABLE with a zero twist."""
    world = boxed_goal(gap_m)
    planner, physics, steps = drive(world, max_s=100.0)
    assert planner.state is PlannerState.UNREACHABLE and physics.contacts == 0
    assert 'no path to the goal even through unknown space' in planner.message
    assert steps[-1].attempt_ended and steps[-1].command == (0.0, 0.0)
    assert physics.time_s < 60.0  # a lap round the box, not the time bound
    # Afterwards every scan gets a zero twist and the state stays.
    lidar = Lidar(world.sensor, physics.wall_geometry())
    later = planner.step(physics.time_s + 0.1, physics.pose, lidar.angles,
                         lidar.scan(physics.pose), lidar.range_min_m)
    assert later.command == (0.0, 0.0) and planner.state is PlannerState.UNREACHABLE


def test_a_gap_the_hard_margin_fits_but_the_tracking_allowance_does_not_is_driven_through():
    """A 0.58 m gap: 2 (r + hard margin) fits, not with the allowance: at the hard margin, goal."""
    gap_m = 0.58
    radius = boxed_goal().robot_radius_m
    assert 2 * (radius + HARD_MARGIN_M) < gap_m \
        < 2 * (radius + HARD_MARGIN_M + RESOLUTION_M * math.sqrt(0.5))
    world = boxed_goal(gap_m)
    planner, physics, _ = drive(world, max_s=100.0)
    assert planner.state is PlannerState.GOAL_REACHED and physics.contacts == 0
    assert 0 < planner.tight_plans < planner.plans


def test_bad_input_is_refused_with_a_zero_twist():
    """An old stamp, a non-finite pose, a scan without a valid beam: INVALID_INPUT, no motion."""
    world = wall_ahead()
    planner = OptimisticReplanner(RobotModel.of(world))
    physics = PhysicsWorld(world, PHYSICS_DT_S)
    lidar = Lidar(world.sensor, physics.wall_geometry())
    scan = lidar.scan(physics.pose)
    first = planner.step(1.0, physics.pose, lidar.angles, scan, lidar.range_min_m)
    assert first.accepted and first.command[0] > 0.0  # straight ahead, no turn needed
    for stamp, pose, ranges in ((1.0, physics.pose, scan),
                                (1.1, (math.nan, 0.0, 0.0), scan),
                                (1.2, physics.pose, np.full_like(scan, math.nan))):
        step = planner.step(stamp, pose, lidar.angles, ranges, lidar.range_min_m)
        assert not step.accepted and step.command == (0.0, 0.0)
        assert planner.state is PlannerState.INVALID_INPUT
    assert path_length(planner.path.points) == 0.0  # one pose: nothing refused was kept
