"""Tests of local_planner.py: one planning step on a scan's local problem, the hit memory."""


import numpy as np
import pytest
from scipy import ndimage

from ehpf_ros.learning.routes import smooth_corners
from ehpf_ros.planning.local_planner import (centred_in_gaps, plan_on_problem, PlannerConfig,
                                             PlanStatus,
                                             straighten, TAUT_CUT_M, TAUT_PASSES)
from ehpf_ros.planning.local_problem import build_local_problem, line_samples
from ehpf_ros.planning.projection import ProjectionMethod
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.scan_view import ScanView
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.model import path_length, Sensor
from ehpf_ros.world.scan import clean_ranges, ScanError

FULL_CIRCLE = np.arange(360) * np.pi / 180.0
SENSOR = Sensor(range_m=1.5, fov_rad=2 * np.pi, beams=360)
RADIUS = 0.2  # [m]
PROPERTY_SCANS = 25


ROBOT = RobotModel(RADIUS, SENSOR, (-10.0, -10.0, 10.0, 10.0), 0.1, (5.0, 0.0))


def plan_scan(pose, angles, ranges, goal, config=PlannerConfig()):
    """Plan one scan as the navigator does: its ScanView's local problem, then plan_on_problem."""
    view = ScanView(pose, angles, ranges, clean_ranges(ranges, 0.0, SENSOR.range_m), 0.0, ROBOT,
                    config)
    return plan_on_problem(view.problem, goal, (), config)


def ranges_among(walls, pose):
    """Return an analytic 360-beam scan at ``pose`` among wall centre lines (0.1 m thick)."""
    geometry = WallGeometry.of(np.asarray(walls, float).reshape(-1, 4), 0.05)
    return cast_rays(np.asarray(pose[:2], float), FULL_CIRCLE + pose[2], geometry, SENSOR.range_m)


@pytest.mark.parametrize('seed', range(4))
def test_a_scan_posed_at_two_margins_gives_the_problems_built_at_each(seed):
    """What the margins share is read once; each margin's problem is the one built alone."""
    rng = np.random.default_rng(seed)
    walls, pose = random_walls(rng, 5), (0.0, 0.0, rng.uniform(-np.pi, np.pi))
    ranges = ranges_among(walls, pose)
    view = ScanView(pose, FULL_CIRCLE, ranges, clean_ranges(ranges, 0.0, SENSOR.range_m), 0.0,
                    ROBOT, PlannerConfig())
    for margin in (0.1, 0.06, 0.0, 0.1):
        shared = view.problem_with_margin(margin)
        alone = build_local_problem(pose, FULL_CIRCLE, ranges, SENSOR.range_m, SENSOR.fov_rad,
                                    RADIUS, PlannerConfig().resolution_m, margin)
        for name in ('sensed', 'obstacles', 'reachable'):
            assert np.array_equal(getattr(shared, name), getattr(alone, name)), name
        assert np.array_equal(shared.grid.free, alone.grid.free)
        assert len(shared.arcs) == len(alone.arcs)
        for a, b in zip(shared.arcs, alone.arcs):
            assert np.array_equal(a.points, b.points) and a.kind is b.kind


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


def segment_samples(segment):
    """Return points along a polyline, as line_is_reachable samples each of its segments."""
    return np.vstack([line_samples(a, b, 0.05) for a, b in zip(segment[:-1], segment[1:])])


def test_a_step_in_the_open_is_one_straight_segment_to_q_p():
    """No walls: the segment runs from the robot straight to q_p on the line of sight."""
    plan = plan_scan((0.0, 0.0, 0.0), FULL_CIRCLE, np.full(360, np.inf), (5.0, 0.0))
    assert plan.status is PlanStatus.SEGMENT
    assert plan.projected.method is ProjectionMethod.LINE_OF_SIGHT
    assert plan.segment[0] == pytest.approx((0.0, 0.0))
    assert plan.segment[-1] == pytest.approx(plan.projected.xy)
    assert len(plan.segment) == 2  # straightened: the chord is free
    # The free C-space: the sensed disc less the robot radius and the wall margin at its rim.
    disc_cells = np.pi * (SENSOR.range_m - RADIUS - PlannerConfig().wall_margin_m) ** 2 / 0.05 ** 2
    # The chord needed no field: it is solved on the first read, not in the step's time.
    times = plan.times
    assert plan.has_field and times.field_ms == 0.0
    assert np.isfinite(plan.field.potential).sum() == plan.problem.reachable.sum() \
        > 0.9 * disc_cells
    assert plan.field is plan.field and plan.field.solve_ms > 0.0
    assert min(times.projection_ms, times.descent_ms) > 0.0
    assert times.total_ms == pytest.approx(times.local_problem_ms + times.projection_ms
                                           + times.field_ms + times.descent_ms)


def test_the_field_segment_bends_round_a_wall():
    """A wall across the view: the segment reaches a q_p past the wall's end and avoids it."""
    walls = [[0.9, -0.35, 0.9, 1.3]]
    plan = plan_scan((0.0, 0.0, 0.0), FULL_CIRCLE, ranges_among(walls, (0, 0, 0)), (8.0, 0.0),
                     PlannerConfig(straighten=False))
    assert plan.status is PlanStatus.SEGMENT and plan.projected.method is ProjectionMethod.GA
    assert len(plan.segment) > 5  # the descended streamline, not a chord
    assert plan.segment[-1] == pytest.approx(plan.projected.xy)
    samples = segment_samples(plan.segment)
    assert plan.problem.is_reachable(samples).all()


def plans_round_a_post(post, goal):
    """Return the plans of a scan with a post hiding the goal: pulled taut, and unstraightened."""
    walls = [[post[0], post[1] - 0.02, post[0], post[1] + 0.02]]
    ranges = ranges_among(walls, (0.0, 0.0, 0.0))
    taut = plan_scan((0.0, 0.0, 0.0), FULL_CIRCLE, ranges, goal)
    streamline = plan_scan((0.0, 0.0, 0.0), FULL_CIRCLE, ranges, goal,
                           PlannerConfig(straighten=False))
    assert taut.status is PlanStatus.SEGMENT and taut.projected.method is ProjectionMethod.GA
    assert taut.projected.xy == pytest.approx(streamline.projected.xy)
    assert taut.segment[-1] == pytest.approx(taut.projected.xy)
    assert not taut.problem.line_is_reachable((0.0, 0.0), taut.projected.xy)
    return taut, streamline


@pytest.mark.parametrize('post, goal', [((0.6, 0.05), (1.2, 0.0)), ((0.6, 0.0), (1.2, 0.0))])
def test_a_segment_round_a_post_is_pulled_taut(post, goal):
    """
    A post hides the goal: the segment to q_p beside it keeps close to the straight chord.

    The streamline, straightened alone, keeps its own points, which bend wide of the post (over
    1.25 times the chord here); cut at its corners as far as the free C-space allows, the segment
    is within 15 % of the chord, a lower bound on any way there, and still reachable throughout.
    """
    taut, streamline = plans_round_a_post(post, goal)
    chord_m = float(np.linalg.norm(taut.projected.xy))
    assert path_length(straighten(streamline.segment, streamline.problem)) > 1.25 * chord_m
    assert path_length(taut.segment) < 1.15 * chord_m
    assert taut.problem.is_reachable(segment_samples(taut.segment)).all()


def test_a_taut_segment_that_clips_an_unreachable_cell_gives_way_to_the_straightened_one():
    """
    Here a cut's remaining piece of an edge samples a cell the whole edge's samples missed.

    The segment is then the straightened streamline (reachable on its own samples), not the cut.
    """
    taut, streamline = plans_round_a_post((0.5, 0.1), (1.1, 0.2))
    straight = straighten(streamline.segment, streamline.problem)
    cut = smooth_corners(straight, taut.problem, TAUT_CUT_M, TAUT_PASSES)
    assert not taut.problem.is_reachable(segment_samples(straighten(cut, taut.problem))).all()
    assert path_length(cut) < path_length(straight)
    assert taut.segment == pytest.approx(straight)
    assert taut.problem.is_reachable(segment_samples(taut.segment)).all()


@pytest.mark.parametrize('seed', range(PROPERTY_SCANS))
def test_segments_never_enter_inflated_obstacle_cells(seed):
    """Random seeded clutter: every point of every segment is reachable and clear of hits."""
    rng = np.random.default_rng(seed)
    walls = random_walls(rng, int(rng.integers(2, 6)))
    pose = (0.0, 0.0, float(rng.uniform(-np.pi, np.pi)))
    goal = 6.0 * np.array([np.cos(g := rng.uniform(-np.pi, np.pi)), np.sin(g)])
    plan = plan_scan(pose, FULL_CIRCLE, ranges_among(walls, pose), goal)
    if plan.status is not PlanStatus.SEGMENT:
        assert plan.projected is None and plan.problem.arcs == ()
        return
    problem = plan.problem
    samples = segment_samples(plan.segment)
    cells = problem.grid.cell_of(samples)
    assert not problem.obstacles[cells[:, 0], cells[:, 1]].any()
    assert problem.is_reachable(samples).all()
    if len(problem.hits) and not problem.robot_freed:
        d = np.linalg.norm(samples[:, None] - problem.hits[None], axis=-1).min(axis=1)
        assert d.min() > RADIUS


@pytest.mark.parametrize('seed', range(5))
def test_segment_cost_checks_each_segment_as_line_is_reachable_does(seed):
    """The batch of segments (taut pulls, corner cuts) is judged as each one alone."""
    rng = np.random.default_rng(seed)
    walls = random_walls(rng, 4)
    pose = (0.0, 0.0, 0.0)
    ranges = ranges_among(walls, pose)
    view = ScanView(pose, FULL_CIRCLE, ranges, clean_ranges(ranges, 0.0, SENSOR.range_m), 0.0,
                    ROBOT, PlannerConfig())
    # Short segments across the edge of the reachable cells, where a sample more or less counts.
    problem = view.problem
    edge = problem.reachable & ~ndimage.binary_erosion(problem.reachable)
    starts = problem.grid.centre_of(np.argwhere(edge)[rng.integers(0, edge.sum(), 400)])
    ends = starts + rng.uniform(-0.15, 0.15, (400, 2)) * (rng.random((400, 1)) > 0.05)
    lengths, reachable = problem.segment_cost(starts, ends)
    alone = [problem.line_is_reachable(a, b) for a, b in zip(starts, ends)]
    assert reachable.tolist() == alone
    assert 0 < sum(alone) < len(alone)  # both kinds among them
    assert lengths == pytest.approx(np.linalg.norm(ends - starts, axis=1))


def test_a_newly_seen_wall_blocks_the_segment_and_a_side_wall_does_not():
    """A wall across the segment blocks it; one beside it or behind does not."""
    segment = np.array([[0.0, 0.0], [1.2, 0.0]])

    def view_of(walls):
        ranges = ranges_among(walls, (0, 0, 0))
        return ScanView((0.0, 0.0, 0.0), FULL_CIRCLE, ranges,
                        clean_ranges(ranges, 0.0, SENSOR.range_m), 0.0,
                        ROBOT, PlannerConfig())

    assert view_of([[0.8, -1.0, 0.8, 1.0]]).blocks(segment)
    assert not view_of([[-1.0, 0.5, 1.5, 0.5]]).blocks(segment)  # 0.45 m from its surface
    # A robot that brushes a wall behind it (touching its surface) may still drive away
    # from that wall, but not into it.
    brushing = view_of([[-0.25, -1.0, -0.25, 1.0]])
    assert brushing.problem.robot_freed
    assert not brushing.blocks(segment)
    assert brushing.blocks(np.array([[0.0, 0.0], [-0.1, 0.0]]))
    # What moves blocks the segment, but not where only what stands is asked about.
    across = view_of([[0.8, -1.0, 0.8, 1.0]])
    moving = np.isfinite(across.cleaned) & (across.cleaned < 1.0)
    across.set_moving(moving)
    assert across.moving.sum() == moving.sum() > 0
    assert across.blocks(segment) and not across.blocks(segment, standing=True)
    assert across.hit_distance([[0.8, 0.0]], standing=True)[0] > 0.5


def test_bad_scans_raise_scan_error_and_an_all_inf_scan_plans():
    """Malformed scans raise ScanError for the node to report; no return at all is open space."""
    def build(pose, angles, ranges):
        return build_local_problem(pose, angles, ranges, SENSOR.range_m, SENSOR.fov_rad, RADIUS)

    for angles, ranges in (([], []), (FULL_CIRCLE, np.ones(10)),
                           (FULL_CIRCLE, np.full(360, np.nan))):
        with pytest.raises(ScanError):
            build((0, 0, 0), angles, ranges)
    with pytest.raises(ScanError):
        build((0, np.nan, 0), FULL_CIRCLE, np.ones(360))
    plan = plan_scan((0, 0, 0), FULL_CIRCLE, np.full(360, np.inf), (5.0, 0.0))
    assert plan.status is PlanStatus.SEGMENT


def test_an_enclosed_robot_has_no_frontier():
    """Walls all round within the range: no frontier, no segment (stuck or unreachable)."""
    box = [[-0.7, -0.7, 0.7, -0.7], [0.7, -0.7, 0.7, 0.7],
           [0.7, 0.7, -0.7, 0.7], [-0.7, 0.7, -0.7, -0.7]]
    plan = plan_scan((0, 0, 0), FULL_CIRCLE, ranges_among(box, (0, 0, 0)), (5.0, 0.0))
    assert plan.status is PlanStatus.NO_FRONTIER
    assert plan.projected is None and plan.field is None and plan.segment.shape == (0, 2)


def test_a_segment_through_a_gap_is_pushed_into_its_band_of_clearance():
    """
    centred_in_gaps: a segment 3 cm off the middle of a gap leaves it clear by the clearance.

    The gap between two rows of returns (y = -0.29 and 0.29) leaves a band of clearance 0.26 m
    2 cm wide; the segment crosses it along y = 0.03. Pushed off the nearer row, every inner
    point ends at least the clearance (less a millimetre) from both, and the ends stay. In a gap
    too narrow for the clearance (rows at +-0.24) the points settle in its middle.
    """
    xs = np.arange(-0.5, 0.5, 0.005)
    segment = np.array([[-1.0, 0.03], [1.0, 0.03]])

    def rows(half_gap_m):
        return np.vstack([np.column_stack([xs, np.full_like(xs, side * half_gap_m)])
                          for side in (-1, 1)])

    for half_gap, least in ((0.29, 0.259), (0.24, 0.239)):
        hits = rows(half_gap)
        centred = centred_in_gaps(segment, hits, 0.26, 0.025)
        assert centred[[0, -1]] == pytest.approx(segment)
        distance = np.min(np.linalg.norm(centred[1:-1, None] - hits[None], axis=2), axis=1)
        assert distance.min() >= least
    assert np.abs(centred[np.abs(centred[:, 0]) < 0.4, 1]).max() < 0.001  # the middle
