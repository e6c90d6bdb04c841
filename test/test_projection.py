"""Tests of projection.py: the fitness functions, the DEAP GA and the choice of q_p."""

import random
import runpy
import warnings

import numpy as np
import pytest

from ehpf_ros import projection
from ehpf_ros.local_problem import build_local_problem
from ehpf_ros.physics import cast_rays, WallGeometry
from ehpf_ros.projection import (choose_projected_point, fitness_eq5, fitness_eq6, GAConfig,
                                 ga_minimise, ProjectionMethod, visited_penalty)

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


def test_eq6_adds_the_inverse_distance_to_each_obstacle_end():
    """Eq. 5 plus w / |r - r_obst| summed over the arc's ends."""
    ends = np.array([[3.0, 5.0], [3.0, 2.0]])  # 1 m and 2 m from r = (3, 4)
    assert fitness_eq6((0, 0), (3, 4), (6, 0), ends, obstacle_weight=1.0) == \
        pytest.approx(10.0 + 1.0 + 0.5)
    assert fitness_eq6((0, 0), (3, 4), (6, 0), ends, obstacle_weight=0.1) == \
        pytest.approx(10.15)
    assert fitness_eq6((0, 0), (3, 4), (6, 0), np.zeros((0, 2))) == pytest.approx(10.0)


def test_the_visited_penalty_is_a_cone_per_visited_point():
    """Each visited point within R adds w (1 - d / R); nothing beyond R."""
    visited = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert visited_penalty((0.5, 0.0), visited, 2.0, 1.0) == pytest.approx(2.0)  # 1.0 + 1.0
    assert visited_penalty((0.0, 0.0), visited, 2.0, 1.0) == pytest.approx(2.0)  # 2.0 + 0.0
    assert visited_penalty((3.0, 0.0), visited, 2.0, 1.0) == 0.0
    assert visited_penalty((0.5, 0.0), NO_VISITS, 2.0, 1.0) == 0.0


def test_the_ga_finds_the_minimum_of_a_smooth_table_reproducibly():
    """A V-shaped table of 100 positions: the GA returns its bottom, the same for one seed."""
    table = np.abs(np.arange(100) - 37.0)
    config = GAConfig(seed=5)
    assert ga_minimise(table, config, stream=0) == 37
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
