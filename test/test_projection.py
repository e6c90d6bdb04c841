"""Tests of projection.py: the fitness functions, the DEAP GA and the choice of q_p."""

import random
import runpy
import warnings

import numpy as np
import pytest

from ehpf_ros import projection
from ehpf_ros.local_problem import build_local_problem
from ehpf_ros.physics import cast_rays, WallGeometry
from ehpf_ros.projection import (choose_projected_point, fitness_eq5, GAConfig,
                                 ga_minimise, KnownGeometry, ProjectionMethod, visited_penalty,
                                 wall_continuations)

FULL_CIRCLE = np.arange(360) * np.pi / 180.0
RANGE = 1.5  # [m]
RADIUS = 0.2  # [m]
NO_VISITS = np.zeros((0, 2))


def problem_among(walls, pose=(0.0, 0.0, 0.0)):
    """Return the local problem of an analytic 360-beam scan among wall centre lines."""
    walls = np.asarray(walls, float).reshape(-1, 4)
    ranges = cast_rays(np.asarray(pose[:2], float), FULL_CIRCLE + pose[2],
                       WallGeometry.of(walls, 0.05), RANGE) if len(walls) \
        else np.full(360, np.inf)
    return build_local_problem(pose, FULL_CIRCLE, ranges, RANGE, 2 * np.pi, RADIUS)


def test_eq5_is_the_length_of_the_route_through_the_via_point():
    """|q_s - r| + |r - q_g| for a 3-4-5 triangle on each side."""
    assert fitness_eq5((0, 0), (3, 4), (6, 0)) == pytest.approx(10.0)
    values = fitness_eq5((0, 0), np.array([[3, 4], [3, 0]]), (6, 0))
    assert values == pytest.approx([10.0, 6.0])


def test_the_visited_penalty_is_a_cone_per_visited_point():
    """Each visited point within R adds w (1 - d / R); nothing beyond R."""
    visited = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert visited_penalty((0.5, 0.0), visited, 2.0, 1.0) == pytest.approx(2.0)  # 1.0 + 1.0
    assert visited_penalty((0.0, 0.0), visited, 2.0, 1.0) == pytest.approx(2.0)  # 2.0 + 0.0
    assert visited_penalty((3.0, 0.0), visited, 2.0, 1.0) == 0.0
    assert visited_penalty((0.5, 0.0), NO_VISITS, 2.0, 1.0) == 0.0


def test_the_ga_finds_the_minimum_of_a_smooth_table_reproducibly():
    """
    A V-shaped table of 100 positions: the GA returns its bottom, the same for one seed.

    With more positions than individuals the population starts on every other position, and
    the GA may stop one position off the bottom.
    """
    table = np.abs(np.arange(100) - 37.0)
    config = GAConfig(seed=5)
    assert abs(ga_minimise(table, config, stream=0) - 37) <= 1
    assert ga_minimise(table[:50], config, stream=0) == 37  # one individual per position
    assert ga_minimise(table, config, stream=0) == ga_minimise(table, config, stream=0)
    assert ga_minimise(table, GAConfig(exhaustive=True), stream=0) == 37
    before = random.getstate()
    ga_minimise(table, config, stream=1)
    assert random.getstate() == before  # the global stream is restored


def test_the_goal_in_view_is_the_projected_point():
    """A reachable goal inside the sensed disc ends the segment at the goal itself."""
    problem = problem_among([])
    chosen = choose_projected_point(problem, (0.7, -0.4), NO_VISITS, GAConfig())
    assert chosen.method is ProjectionMethod.GOAL
    assert chosen.xy == pytest.approx((0.7, -0.4))
    assert chosen.arc_index is None


def test_a_free_line_of_sight_meets_the_frontier_towards_the_goal():
    """Open space: q_p is on the usable circle, exactly in the goal's direction."""
    problem = problem_among([])
    chosen = choose_projected_point(problem, (6.0, 8.0), NO_VISITS, GAConfig())
    assert chosen.method is ProjectionMethod.LINE_OF_SIGHT
    assert np.array(chosen.xy) == pytest.approx(problem.usable_radius_m * np.array([0.6, 0.8]))


@pytest.mark.parametrize('exhaustive', [False, True])
def test_q_p_lies_beyond_the_nearer_end_of_a_wall_across_the_line_of_sight(exhaustive):
    """A wall across the view, its lower end nearer the line of sight: q_p passes below it."""
    wall = [[0.9, -0.35, 0.9, 1.3]]  # lower end 0.35 m below the line of sight, upper 1.3 above
    problem = problem_among(wall)
    chosen = choose_projected_point(problem, (8.0, 0.0), NO_VISITS,
                                    GAConfig(exhaustive=exhaustive))
    assert chosen.method is ProjectionMethod.GA
    x, y = chosen.xy
    assert x > 0.9  # past the wall's line
    assert y < -0.35 - RADIUS  # beyond its nearer end with the disk clear of it
    assert problem.is_reachable(np.array([chosen.xy]))[0]
    # The same scan rotated by 180 degrees about the line of sight gives the mirror image.
    mirrored = problem_among([[0.9, 0.35, 0.9, -1.3]])
    twin = choose_projected_point(mirrored, (8.0, 0.0), NO_VISITS,
                                  GAConfig(exhaustive=exhaustive))
    assert twin.xy[1] > 0.35 + RADIUS


def test_visited_points_turn_the_choice_away_from_where_the_robot_was():
    """A wall symmetric about the line of sight: a visit near one end sends q_p to the other."""
    problem = problem_among([[0.9, -1.0, 0.9, 1.0]])
    config = GAConfig(exhaustive=True)
    free_choice = choose_projected_point(problem, (8.0, 0.0), NO_VISITS, config)
    side = np.sign(free_choice.xy[1])
    visited = np.array([[1.2, side * 1.0]])
    steered = choose_projected_point(problem, (8.0, 0.0), visited, config)
    assert np.sign(steered.xy[1]) == -side


def test_no_free_arc_left_gives_none():
    """Enclosed, or every arc excluded: no projected point (the node reports stuck)."""
    box = [[-0.6, -0.6, 0.6, -0.6], [0.6, -0.6, 0.6, 0.6],
           [0.6, 0.6, -0.6, 0.6], [-0.6, 0.6, -0.6, -0.6]]
    assert choose_projected_point(problem_among(box), (5.0, 0.0), NO_VISITS, GAConfig()) is None
    open_problem = problem_among([[0.9, -1.0, 0.9, 1.0]])
    everything = range(len(open_problem.arcs))
    assert choose_projected_point(open_problem, (5.0, 0.0), NO_VISITS, GAConfig(),
                                  excluded_arcs=everything) is None


def test_creator_classes_are_created_once():
    """Running the module's code again does not create the DEAP classes again."""
    via_point = projection.creator.EhpfViaPoint
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        runpy.run_path(projection.__file__)  # a second import, leaving sys.modules alone
    assert not [w for w in caught if 'already been created' in str(w.message)]
    assert projection.creator.EhpfViaPoint is via_point


def test_the_cost_to_go_is_straight_where_clear_and_round_a_known_wall_else():
    """KnownGeometry: the straight distance past nothing; round a 2 m wall, its grid length."""
    wall = np.stack([np.zeros(81), np.linspace(-1.0, 1.0, 81)], axis=1)  # x = 0, |y| <= 1
    known = KnownGeometry(wall, (1.0, 0.0), np.array([[-1.0, 0.0]]), RADIUS)
    assert known.cost_to_goal([[1.0, 3.0]]) == pytest.approx([3.0])  # clear: exactly straight
    # Round either end: two legs of sqrt(1 + 1.2^2) = 3.12 m past the end inflated by the
    # radius; the 16-connected path between the centres of 0.2 m cells is at most 12 % long.
    cost = known.cost_to_goal([[-1.0, 0.0]])[0]
    assert 2.0 * np.hypot(1.0, 1.2) * 0.98 < cost < 2.0 * np.hypot(1.0, 1.2) * 1.12
    fine = KnownGeometry(wall, (1.0, 0.0), np.array([[-1.0, 0.0]]), RADIUS, resolution=0.05)
    assert fine.cost_to_goal([[-1.0, 0.0]])[0] == pytest.approx(2.0 * np.hypot(1.0, 1.2),
                                                                rel=0.03)
    # The way on leads towards an end (bearing +-0.88 rad), not straight into the wall.
    assert abs(abs(known.way_on((-1.0, 0.0))) - np.arctan2(1.2, 1.0)) < 0.3
    # The outer walls seal what lies outside them, and a wall to them seals off the goal.
    boxed = KnownGeometry(wall, (1.0, 0.0), np.array([[-1.0, 0.0]]), RADIUS,
                          bounds=(-2.0, -1.0, 2.0, 1.0))
    assert boxed.cost_to_goal([[-1.0, 0.0], [1.0, 0.5]]) == pytest.approx([np.inf, 0.5])


def test_a_wall_running_out_of_the_range_is_continued_and_a_seen_end_is_not():
    """wall_continuations: points beyond the end the range cut off, along the wall, none else."""
    problem = problem_among([[0.9, -1.1, 0.9, 3.0]])  # lower end seen at 1.42 m, upper cut off
    points = wall_continuations(problem, length_m=1.0)
    assert len(points) == 40
    assert points[:, 0] == pytest.approx(0.9, abs=0.1)  # straight on along the wall
    assert points[:, 1].min() > 1.1 and points[:, 1].max() == pytest.approx(2.2, abs=0.1)
    assert len(wall_continuations(problem_among([[0.9, -1.0, 0.9, 1.0]]))) == 0  # both seen


@pytest.mark.parametrize('exhaustive', [False, True])
def test_the_known_geometry_picks_the_wall_end_in_view_over_the_one_out_of_range(exhaustive):
    """
    A slanted wall, its lower end in view and its upper part cut off by the range.

    Eq. 5 alone passes it on the upper side, nearer the line of sight, as if the wall ended
    where the beams stop seeing it; the look at the known geometry goes round the end it saw.
    """
    problem = problem_among([[0.5, -1.2, 1.4, 2.0]])
    config = GAConfig(exhaustive=exhaustive)
    local = choose_projected_point(problem, (8.0, 0.0), NO_VISITS, config)
    assert local.method is ProjectionMethod.GA and local.xy[1] > 0.5
    known = choose_projected_point(problem, (8.0, 0.0), NO_VISITS, config,
                                   known_hits=np.zeros((0, 2)))
    assert known.method is ProjectionMethod.GA and known.xy[1] < -1.1


def test_the_known_geometry_keeps_the_line_of_sight_only_if_its_way_on_is_clear():
    """Open space now, but a wall seen earlier across the way to the goal: no line of sight."""
    problem = problem_among([])
    earlier = np.stack([np.full(161, 3.0), np.linspace(-4.0, 4.0, 161)], axis=1)
    assert choose_projected_point(problem, (6.0, 0.0), NO_VISITS, GAConfig(),
                                  known_hits=np.zeros((0, 2))).method \
        is ProjectionMethod.LINE_OF_SIGHT
    chosen = choose_projected_point(problem, (6.0, 0.0), NO_VISITS, GAConfig(exhaustive=True),
                                    known_hits=earlier)
    assert chosen.method is ProjectionMethod.GA
    assert abs(chosen.xy[1]) > 0.8  # heading for an end of the known wall


def random_arc_tables(seed, count, most_positions):
    """Return eq. 5 tables (+ a visited penalty) of random arcs of 2..most_positions points."""
    rng = np.random.default_rng(seed)
    tables = []
    for _ in range(count):
        count = int(rng.integers(2, most_positions + 1))
        bearing = rng.uniform(-np.pi, np.pi) + np.linspace(0.0, rng.uniform(0.2, np.pi / 2), count)
        arc = 1.2 * np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
        goal = rng.uniform(3.0, 8.0) * np.array([np.cos(g := rng.uniform(-np.pi, np.pi)),
                                                 np.sin(g)])
        visited = rng.uniform(-1.5, 1.5, (int(rng.integers(0, 4)), 2))
        tables.append(fitness_eq5((0.0, 0.0), arc, goal)
                      + visited_penalty(arc, visited, 1.0, 1.2))
    return tables


def test_the_ga_finds_the_exhaustive_optimum_on_random_arcs():
    """
    The default GA against exhaustive=True on seeded random arcs.

    Up to 50 positions (one arc, the paper's 50 per arc) it finds the exact optimum every time;
    with more (several arcs in one quadrant) it is within half a centimetre of it.
    """
    config = GAConfig(seed=11)
    for stream, table in enumerate(random_arc_tables(1, 60, 50)):
        exact = ga_minimise(table, GAConfig(exhaustive=True), stream)
        assert table[ga_minimise(table, config, stream)] == table[exact]
    gaps = [table[ga_minimise(table, config, stream)] - table.min()
            for stream, table in enumerate(random_arc_tables(2, 60, 150))]
    assert max(gaps) < 0.005
