"""Tests of local_planner.py: planning steps, blocked segments and offline first attempts."""

from dataclasses import replace

import numpy as np
import pytest

from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.planning.local_planner import (HitMemory, plan_on_problem, plan_step, PlannerConfig,
                                             PlanStatus, remember_hits, simulate_first_attempt)
from ehpf_ros.planning.local_problem import (build_local_problem, clean_ranges, line_samples,
                                             ScanError)
from ehpf_ros.planning.navigator import RobotModel, ScanView
from ehpf_ros.planning.projection import ProjectionMethod
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.model import load_world, Sensor

FULL_CIRCLE = np.arange(360) * np.pi / 180.0
SENSOR = Sensor(range_m=1.5, fov_rad=2 * np.pi, beams=360)
RADIUS = 0.2  # [m]
PROPERTY_SCANS = 25
START_SHIFTS_M = (-0.05, 0.0, 0.05)  # [m] in x and in y: the perturbed two_walls starts
START_TURNS_DEG = (-10.0, 0.0, 10.0)  # [deg]


def ranges_among(walls, pose):
    """Return an analytic 360-beam scan at ``pose`` among wall centre lines (0.1 m thick)."""
    geometry = WallGeometry.of(np.asarray(walls, float).reshape(-1, 4), 0.05)
    return cast_rays(np.asarray(pose[:2], float), FULL_CIRCLE + pose[2], geometry, SENSOR.range_m)


def random_walls(rng, count):
    """Return ``count`` random walls 0.5-2.5 m long that keep 0.45 m from the origin."""
    walls = []
    while len(walls) < count:
        a = rng.uniform(-2.0, 2.0, 2)
        b = a + rng.uniform(0.5, 2.5) * np.array([np.cos(t := rng.uniform(0, np.pi)), np.sin(t)])
        t = np.clip(np.dot(-a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        if np.linalg.norm(a + t * (b - a)) > 0.45:
            walls.append([*a, *b])
    return np.array(walls)


def test_a_step_in_the_open_is_one_straight_segment_to_q_p():
    """No walls: the segment runs from the robot straight to q_p on the line of sight."""
    plan = plan_step((0.0, 0.0, 0.0), FULL_CIRCLE, np.full(360, np.inf), SENSOR, RADIUS,
                     (5.0, 0.0))
    assert plan.status is PlanStatus.SEGMENT
    assert plan.projected.method is ProjectionMethod.LINE_OF_SIGHT
    assert plan.segment[0] == pytest.approx((0.0, 0.0))
    assert plan.segment[-1] == pytest.approx(plan.projected.xy)
    assert len(plan.segment) == 2  # straightened: the chord is free
    assert np.isfinite(plan.field.potential).sum() == plan.problem.reachable.sum() > 1900
    times = plan.times
    assert min(times.local_problem_ms, times.projection_ms, times.field_ms,
               times.descent_ms) > 0.0
    assert times.total_ms == pytest.approx(times.local_problem_ms + times.projection_ms
                                           + times.field_ms + times.descent_ms)


def test_the_field_segment_bends_round_a_wall():
    """A wall across the view: the segment reaches a q_p past the wall's end and avoids it."""
    walls = [[0.9, -0.35, 0.9, 1.3]]
    plan = plan_step((0.0, 0.0, 0.0), FULL_CIRCLE, ranges_among(walls, (0, 0, 0)), SENSOR,
                     RADIUS, (8.0, 0.0), config=PlannerConfig(straighten=False))
    assert plan.status is PlanStatus.SEGMENT and plan.projected.method is ProjectionMethod.GA
    assert len(plan.segment) > 5  # the descended streamline, not a chord
    assert plan.segment[-1] == pytest.approx(plan.projected.xy)
    samples = np.vstack([line_samples(a, b, 0.05) for a, b in zip(plan.segment[:-1],
                                                                  plan.segment[1:])])
    assert plan.problem.is_reachable(samples).all()


@pytest.mark.parametrize('seed', range(PROPERTY_SCANS))
def test_segments_never_enter_inflated_obstacle_cells(seed):
    """Random seeded clutter: every point of every segment is reachable and clear of hits."""
    rng = np.random.default_rng(seed)
    walls = random_walls(rng, int(rng.integers(2, 6)))
    pose = (0.0, 0.0, float(rng.uniform(-np.pi, np.pi)))
    goal = 6.0 * np.array([np.cos(g := rng.uniform(-np.pi, np.pi)), np.sin(g)])
    plan = plan_step(pose, FULL_CIRCLE, ranges_among(walls, pose), SENSOR, RADIUS, goal,
                     config=PlannerConfig())
    if plan.status is not PlanStatus.SEGMENT:
        assert plan.projected is None and plan.problem.arcs == ()
        return
    problem = plan.problem
    samples = np.vstack([line_samples(a, b, 0.05) for a, b in zip(plan.segment[:-1],
                                                                  plan.segment[1:])])
    cells = problem.grid.cell_of(samples)
    assert not problem.obstacles[cells[:, 0], cells[:, 1]].any()
    assert problem.is_reachable(samples).all()
    if len(problem.hits) and not problem.robot_freed:
        d = np.linalg.norm(samples[:, None] - problem.hits[None], axis=-1).min(axis=1)
        assert d.min() > RADIUS


def test_a_newly_seen_wall_blocks_the_segment_and_a_side_wall_does_not():
    """A wall across the segment blocks it; one beside it or behind does not."""
    segment = np.array([[0.0, 0.0], [1.2, 0.0]])

    def view_of(walls):
        ranges = ranges_among(walls, (0, 0, 0))
        return ScanView((0.0, 0.0, 0.0), FULL_CIRCLE, ranges,
                        clean_ranges(ranges, 0.0, SENSOR.range_m), 0.0,
                        RobotModel(RADIUS, SENSOR, (-5.0, -5.0, 5.0, 5.0), 0.1, (5.0, 0.0)),
                        PlannerConfig())

    assert view_of([[0.8, -1.0, 0.8, 1.0]]).blocks(segment)
    assert not view_of([[-1.0, 0.5, 1.5, 0.5]]).blocks(segment)  # 0.45 m from its surface
    # A robot that brushes a wall behind it (touching its surface) may still drive away
    # from that wall, but not into it.
    brushing = view_of([[-0.25, -1.0, -0.25, 1.0]])
    assert brushing.problem.robot_freed
    assert not brushing.blocks(segment)
    assert brushing.blocks(np.array([[0.0, 0.0], [-0.1, 0.0]]))


def test_bad_scans_raise_scan_error_and_an_all_inf_scan_plans():
    """Malformed scans raise ScanError for the node to report; no return at all is open space."""
    for angles, ranges in (([], []), (FULL_CIRCLE, np.ones(10)),
                           (FULL_CIRCLE, np.full(360, np.nan))):
        with pytest.raises(ScanError):
            plan_step((0, 0, 0), angles, ranges, SENSOR, RADIUS, (5.0, 0.0))
    with pytest.raises(ScanError):
        plan_step((0, np.nan, 0), FULL_CIRCLE, np.ones(360), SENSOR, RADIUS, (5.0, 0.0))
    plan = plan_step((0, 0, 0), FULL_CIRCLE, np.full(360, np.inf), SENSOR, RADIUS, (5.0, 0.0))
    assert plan.status is PlanStatus.SEGMENT


def test_an_enclosed_robot_has_no_frontier():
    """Walls all round within the range: no frontier, no segment (stuck or unreachable)."""
    box = [[-0.7, -0.7, 0.7, -0.7], [0.7, -0.7, 0.7, 0.7],
           [0.7, 0.7, -0.7, 0.7], [-0.7, 0.7, -0.7, -0.7]]
    plan = plan_step((0, 0, 0), FULL_CIRCLE, ranges_among(box, (0, 0, 0)), SENSOR, RADIUS,
                     (5.0, 0.0))
    assert plan.status is PlanStatus.NO_FRONTIER
    assert plan.projected is None and plan.field is None and plan.segment.shape == (0, 2)


@pytest.fixture(scope='module')
def two_walls_attempt():
    """Return the two_walls world, its offline first attempt and its shortest disk path."""
    world = load_world('two_walls')
    return world, simulate_first_attempt(world), shortest_path(world)


def test_two_walls_first_attempt_reaches_the_goal_clear_of_walls(two_walls_attempt):
    """The paper's first scenario: goal reached, no contact, at most 1.5 x the shortest path."""
    world, attempt, shortest = two_walls_attempt
    assert attempt.reached
    assert attempt.path[0] == pytest.approx(world.start[:2])
    assert attempt.path[-1] == pytest.approx(world.goal)
    assert min_clearance(world, attempt.path) > 0.0  # never closer than the radius to a wall
    ratio = attempt.length_m / shortest.length_m
    print(f'two_walls: {attempt.length_m:.2f} m vs shortest {shortest.length_m:.2f} m '
          f'(x{ratio:.3f}), {attempt.fields} local fields, '
          f'{attempt.fields_before_goal_in_view} before the goal came into view')
    assert 12.0 < shortest.length_m < 12.3
    assert ratio <= 1.35  # the target: at most 1.5, aim 1.25


def test_fields_before_the_goal_in_view_are_counted_up_to_the_first_goal_plan(
        two_walls_attempt):
    """The count the paper reports (6 with its sensor) is the plans before the goal plan."""
    _, attempt, _ = two_walls_attempt
    methods = [plan.projected.method for plan in attempt.plans]
    first_goal = methods.index(ProjectionMethod.GOAL)
    assert attempt.fields_before_goal_in_view == first_goal
    assert attempt.fields == len(attempt.plans) == first_goal + 1
    # Steps of at most the usable radius (1.2 m) along a path of about 15 m, the last 1.5 m in
    # view of the goal: at least 11 fields before it (the paper counts 6 on its figure).
    assert 10 <= attempt.fields_before_goal_in_view <= 14


def test_house_first_attempt_with_a_half_disc_sensor_reaches_the_kitchen():
    """The paper's second scenario: 180 degree, 3 m sensor, from room_1 into the kitchen."""
    world = load_world('house')
    attempt = simulate_first_attempt(world)
    shortest = shortest_path(world)
    assert attempt.reached
    assert min_clearance(world, attempt.path) > 0.0
    ratio = attempt.length_m / shortest.length_m
    print(f'house: {attempt.length_m:.2f} m vs shortest {shortest.length_m:.2f} m '
          f'(x{ratio:.3f}), {attempt.fields} local fields')
    assert ratio <= 1.2


def test_two_walls_first_attempts_from_perturbed_starts_all_stay_within_1_3():
    """
    Starts moved by 5 cm in x and y and turned by 10 degrees: every attempt is short and clear.

    The line of sight meets both walls near their middles, a tie between their ends: without
    the look at the known geometry, such small changes flipped the route and the ratio jumped
    between 1.4 and 2.3. The distribution is printed.
    """
    world = load_world('two_walls')
    ratios = []
    for dx in START_SHIFTS_M:
        for dy in START_SHIFTS_M:
            for turn in START_TURNS_DEG:
                start = (world.start[0] + dx, world.start[1] + dy,
                         world.start[2] + np.radians(turn))
                moved = replace(world, start=start)
                attempt = simulate_first_attempt(world, start=start)
                assert attempt.reached, start
                assert attempt.path[0] == pytest.approx(start[:2])
                assert min_clearance(moved, attempt.path) > 0.0, start
                ratios.append(attempt.length_m / shortest_path(moved).length_m)
    ratios = np.array(ratios)
    print(f'two_walls perturbed starts: {len(ratios)} attempts, ratio min {ratios.min():.3f} '
          f'median {np.median(ratios):.3f} max {ratios.max():.3f}')
    assert ratios.max() <= 1.35  # the target: at most 1.5


def test_remembered_hits_keep_one_point_per_small_cell():
    """remember_hits: the same wall seen twice is kept once; new points are added in order."""
    wall = np.stack([np.linspace(0.0, 1.0, 41), np.zeros(41)], axis=1)  # 2.5 cm apart
    once = remember_hits(np.zeros((0, 2)), wall)
    assert len(once) == 41
    again = remember_hits(once, wall + 0.001)
    assert len(again) == 41 and again == pytest.approx(once)
    more = remember_hits(once, [[5.0, 5.0]])
    assert len(more) == 42 and more[-1] == pytest.approx((5.0, 5.0))


def test_hit_memory_keeps_what_remember_hits_keeps_scan_by_scan():
    """HitMemory.add over overlapping scans: the same points, in the same order."""
    rng = np.random.default_rng(5)
    scans = [rng.uniform(0.0, 0.3, (200, 2)) + 0.1 * k for k in range(6)]
    memory, known = HitMemory(), np.zeros((0, 2))
    for hits in scans:
        memory.add(hits)
        known = remember_hits(known, hits)
    memory.add(np.zeros((0, 2)))
    assert len(memory) == len(known) < 6 * 200
    np.testing.assert_array_equal(memory.points, known)


def test_plan_on_a_built_problem_is_plan_step():
    """plan_on_problem on the scan's local problem gives plan_step's q_p and segment."""
    world = load_world('two_walls')
    walls = WallGeometry.of(world.segments(), world.wall_thickness_m / 2)
    pose = (6.0, 4.6, 2.0)  # wall 1 in view
    ranges = cast_rays(np.array(pose[:2]), FULL_CIRCLE + pose[2], walls, SENSOR.range_m)
    known = np.array([[5.0, 5.7], [6.5, 5.7]])
    step = plan_step(pose, FULL_CIRCLE, ranges, SENSOR, RADIUS, world.goal,
                     known_hits=known, bounds=world.bounds)
    problem = build_local_problem(pose, FULL_CIRCLE, ranges, SENSOR.range_m, SENSOR.fov_rad,
                                  RADIUS, step.problem.grid.resolution)
    plan = plan_on_problem(problem, world.goal, known_hits=known, bounds=world.bounds)
    assert plan.status is step.status is PlanStatus.SEGMENT
    assert plan.projected.xy == pytest.approx(step.projected.xy)
    np.testing.assert_allclose(plan.segment, step.segment)
