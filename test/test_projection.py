"""Tests of projection.py: the fitness functions, the GA and the choice of q_p."""

import random

import numpy as np
import pytest

from ehpf_ros.planning.known_geometry import (KnownGeometry, KnownGeometryCache, known_grid,
                                              wall_continuations)
from ehpf_ros.planning.local_problem import build_local_problem
from ehpf_ros.planning.projection import (choose_projected_point, fitness_eq5, FrontierLine,
                                          ga_minimise, GAConfig, place_visits, ProjectionMethod,
                                          visited_penalty)
from ehpf_ros.sim.physics import cast_rays, WallGeometry

FULL_CIRCLE = np.arange(360) * np.pi / 180.0
RANGE = 1.5  # [m]
RADIUS = 0.2  # [m]
NO_VISITS = np.zeros((0, 2))
# [m] the wall margin the scenes below are laid out for (walls 0.9 m off, a 1.5 m range)
SCENE_MARGIN_M = 0.03


def problem_among(walls, pose=(0.0, 0.0, 0.0)):
    """Return the local problem of an analytic 360-beam scan among wall centre lines."""
    walls = np.asarray(walls, float).reshape(-1, 4)
    ranges = cast_rays(np.asarray(pose[:2], float), FULL_CIRCLE + pose[2],
                       WallGeometry.of(walls, 0.05), RANGE) if len(walls) \
        else np.full(360, np.inf)
    return build_local_problem(pose, FULL_CIRCLE, ranges, RANGE, 2 * np.pi, RADIUS,
                               wall_margin_m=SCENE_MARGIN_M)


def test_eq5_is_the_length_of_the_route_through_the_via_point():
    """|q_s - r| + |r - q_g| for a 3-4-5 triangle on each side."""
    assert fitness_eq5((0, 0), (3, 4), (6, 0)) == pytest.approx(10.0)
    values = fitness_eq5((0, 0), np.array([[3, 4], [3, 0]]), (6, 0))
    assert values == pytest.approx([10.0, 6.0])


def test_the_visited_penalty_is_the_highest_cone_of_a_place_times_its_visits():
    """
    The cone w (1 - d / R) of a place, times its visits, the highest counting; none beyond R.

    A way driven once costs at most w however densely it was planned on (summed, these cones
    gave 3.4 w in its middle); a place planned from three times costs three times as much.
    """
    visited = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert visited_penalty((0.5, 0.0), visited, 2.0, 1.0) == pytest.approx(1.0)  # max(1, 1)
    assert visited_penalty((0.0, 0.0), visited, 2.0, 1.0) == pytest.approx(2.0)  # max(2, 0)
    assert visited_penalty((3.0, 0.0), visited, 2.0, 1.0) == 0.0
    assert visited_penalty((0.5, 0.0), NO_VISITS, 2.0, 1.0) == 0.0
    way = np.column_stack([np.arange(0.0, 3.01, 0.3), np.zeros(11)])  # 0.3 m apart: once each
    along = np.column_stack([np.linspace(0.0, 3.0, 31), np.zeros(31)])
    assert visited_penalty(along, way, 2.0, 1.0).max() == pytest.approx(2.0)
    again = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])  # one place, three visits
    assert visited_penalty((0.5, 0.0), again, 2.0, 1.0) == pytest.approx(3 * 2.0 * 0.6)
    # Each point counts the visited points within R / 4 of it, itself included: the way's first
    # two lie by that place, (0.1, 0) has all three and (0.3, 0).
    both = np.vstack([way, again])
    assert place_visits(both, 1.0).tolist() == [4, 2, 1, 1, 1, 1, 1, 1, 1, 1, 1, 4, 5, 4]
    assert visited_penalty(along, both, 2.0, 1.0, place_visits(both, 1.0)) == \
        pytest.approx(visited_penalty(along, both, 2.0, 1.0))


def test_the_ga_finds_the_minimum_of_a_smooth_function_reproducibly():
    """
    A V-shaped fitness of u seeded on ten positions: the GA goes on to its bottom between them.

    The same seed gives the same answer, and the global random stream is restored.
    """
    def fitness(u):
        return np.abs(np.asarray(u) - 0.3712)

    seeds = np.linspace(0.0, 1.0, 10)  # the nearest is 0.333, 0.038 off
    config = GAConfig(seed=5)
    found = ga_minimise(fitness, seeds, config, stream=0)
    assert abs(found - 0.3712) < 0.005
    assert found == ga_minimise(fitness, seeds, config, stream=0)
    before = random.getstate()
    ga_minimise(fitness, seeds, config, stream=1)
    assert random.getstate() == before


def test_the_ga_does_not_depend_on_draws_from_the_module_level_random():
    """Another thread drawing from ``random`` while the GA runs does not change its answer."""
    def fitness(u):
        return np.abs(np.asarray(u) - 0.6179)

    def drawing_fitness(u):
        random.random()  # as a thread beside it would, once per generation
        return fitness(u)

    seeds = np.linspace(0.0, 1.0, 10)
    config = GAConfig(seed=2)
    assert ga_minimise(drawing_fitness, seeds, config, stream=3) == ga_minimise(
        fitness, seeds, config, stream=3)


def test_a_frontier_line_runs_straight_between_beams_and_jumps_across_gaps():
    """Joined positions interpolate point and value; across a gap or arcs it takes an end."""
    points = np.array([[0.0, 1.0], [0.1, 1.0], [0.2, 1.0], [0.9, 1.0], [1.0, 1.0]])
    line = FrontierLine(points, np.array([0, 0, 0, 0, 1]), np.arange(5.0), max_gap_m=0.15)
    assert line.joined.tolist() == [True, True, False, False]
    u = line.u_of_positions()
    np.testing.assert_allclose(line.at(u)[0], points)
    middle, value, owner = line.at([(u[0] + u[1]) / 2])
    np.testing.assert_allclose(middle, [[0.05, 1.0]])
    assert value == pytest.approx([0.5]) and owner.tolist() == [0]
    across, _, _ = line.at([u[2] + 0.3 * (u[3] - u[2])])
    np.testing.assert_allclose(across, [points[2]])  # the nearer end of the gap
    assert line.at([u[3] + 0.8 * (u[4] - u[3])])[2].tolist() == [1]


def frontier_case(rng, spacing_rad):
    """Return (robot, goal, a frontier line, its exact eq. 5) of a random arc and goal."""
    count = int(rng.integers(3, 40))
    bearing = rng.uniform(-np.pi, np.pi) + spacing_rad * np.arange(count)
    arc = 1.2 * np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
    goal = rng.uniform(3.0, 8.0) * np.array([np.cos(g := rng.uniform(-np.pi, np.pi)),
                                             np.sin(g)])
    line = FrontierLine(arc, np.zeros(count, dtype=int), np.linalg.norm(goal - arc, axis=1),
                        max_gap_m=1.0)

    def fitness(u):
        points, _, _ = line.at(u)
        return fitness_eq5((0.0, 0.0), points, goal)
    return line, fitness


def test_the_ga_searches_between_the_beams_and_its_parameters_count():
    """
    Random arcs with beams 10 degrees apart: the GA beats the best beam wherever it can.

    Exhaustive over the beams is the baseline; the GA, started on them, ends no worse on every
    arc and better on many (a quarter at least: it stops after two generations without gain).
    A GA of 4 individuals and 2 generations does measurably worse than the paper's 50 and 20:
    population and generations have an effect.
    """
    rng = np.random.default_rng(3)
    gains, small_gains = [], []
    for stream in range(40):
        line, fitness = frontier_case(rng, np.radians(10.0))
        beams = float(fitness(line.u_of_positions()).min())
        found = float(fitness([ga_minimise(fitness, line.u_of_positions(), GAConfig(),
                                           stream)])[0])
        small = float(fitness([ga_minimise(fitness, line.u_of_positions(),
                                           GAConfig(population=4, generations=2), stream)])[0])
        assert found <= beams + 1e-4  # a 16-bit gene lies within 1 / 65535 of the beam
        gains.append(beams - found)
        small_gains.append(beams - small)
    assert np.mean(np.array(gains) > 1e-4) >= 0.25
    assert np.mean(gains) > 1.5 * np.mean(small_gains)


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


def test_a_line_to_the_goal_is_clear_past_nothing_known_and_off_the_grid_only_unbounded():
    """
    KnownGeometry.clear_to_goal: blocked through a known wall or a likely one, clear round it.

    Far off the grid lies nothing known (clear), unless the outer walls bound the world: then
    what lies outside them is not a way to the goal.
    """
    wall = np.stack([np.zeros(81), np.linspace(-1.0, 1.0, 81)], axis=1)  # x = 0, |y| <= 1
    known = KnownGeometry(wall, (1.0, 0.0), np.array([[-1.0, 0.0]]), RADIUS)
    far = [-40.0, 80.0]  # far off the grid, the line to the goal passing 1 m above the wall
    assert known.clear_to_goal([[-1.0, 0.0], [-1.0, 4.0], [1.0, 3.0], far]).tolist() == \
        [False, True, True, True]
    likely = np.stack([np.zeros(41), np.linspace(1.0, 3.0, 41)], axis=1)  # the wall run on
    guessed = KnownGeometry(wall, (1.0, 0.0), np.array([[-1.0, 0.0]]), RADIUS,
                            likely_hits=likely)
    assert guessed.clear_to_goal([[-1.0, 4.0], [1.0, 3.0]]).tolist() == [False, True]
    boxed = KnownGeometry(wall, (1.0, 0.0), np.array([[-1.0, 0.0]]), RADIUS,
                          bounds=(-2.0, -5.0, 2.0, 5.0))
    assert boxed.clear_to_goal([[1.0, 1.5], [3.0, 0.5], far]).tolist() == [True, False, False]


def test_the_known_geometry_is_shared_where_the_places_leave_its_grid_the_same():
    """KnownGeometryCache: places inside the outer walls share one; any other input does not."""
    wall = np.stack([np.zeros(81), np.linspace(-1.0, 1.0, 81)], axis=1)
    bounds = (-2.0, -2.0, 2.0, 2.0)
    cache = KnownGeometryCache()
    first = cache.get(wall, (1.0, 0.0), [[-1.0, 0.0]], RADIUS, bounds=bounds)
    # Other places, the same grid (the bounds cut both): the same geometry and search.
    assert known_grid(wall, (1.0, 0.0), [[-1.5, 1.5]], bounds=bounds).shape == first.grid.shape
    assert cache.get(wall, (1.0, 0.0), [[-1.5, 1.5], [0.5, -1.0]], RADIUS,
                     bounds=bounds) is first
    # Which equals a geometry built afresh for those places.
    fresh = KnownGeometry(wall, (1.0, 0.0), [[-1.5, 1.5], [0.5, -1.0]], RADIUS, bounds=bounds)
    assert first.cost_to_goal([[-1.0, 0.5]]) == pytest.approx(fresh.cost_to_goal([[-1.0, 0.5]]))
    # Another grid, other bounds, return, goal, radius or likely hits: built anew.
    others = [cache.get(wall, (1.0, 0.0), [[-1.0, 0.0], [2.5, 0.0]], RADIUS),
              cache.get(wall, (1.0, 0.0), [[-1.0, 0.0]], RADIUS, bounds=(-2.0, -2.0, 2.0, 2.2)),
              cache.get(wall[:-1], (1.0, 0.0), [[-1.0, 0.0]], RADIUS, bounds=bounds),
              cache.get(wall, (1.0, 0.2), [[-1.0, 0.0]], RADIUS, bounds=bounds),
              cache.get(wall, (1.0, 0.0), [[-1.0, 0.0]], RADIUS + 0.01, bounds=bounds),
              cache.get(wall, (1.0, 0.0), [[-1.0, 0.0]], RADIUS, likely_hits=[[0.0, 1.2]],
                        bounds=bounds)]
    assert all(other is not first for other in others)
    # It keeps the last SIZE geometries: the first was pushed out by the six since.
    assert cache.get(wall, (1.0, 0.0), [[-1.0, 0.0]], RADIUS, bounds=bounds) is not first


def test_a_wall_running_out_of_the_range_is_continued_and_a_seen_end_is_not():
    """wall_continuations: points beyond the end the range cut off, along the wall, none else."""
    problem = problem_among([[0.9, -1.1, 0.9, 3.0]])  # lower end seen at 1.42 m, upper cut off
    points = wall_continuations(problem, length_m=1.0)
    assert len(points) == 40
    assert points[:, 0] == pytest.approx(0.9, abs=0.1)  # straight on along the wall
    assert points[:, 1].min() > 1.1 and points[:, 1].max() == pytest.approx(2.2, abs=0.1)
    assert len(wall_continuations(problem_among([[0.9, -1.0, 0.9, 1.0]]))) == 0  # both seen


def test_a_wall_going_behind_a_nearer_one_is_continued_through_its_shadow_only():
    """
    wall_continuations: a wall whose returns stop where a nearer wall hides it goes on unseen.

    The far wall (y = 1.2) is seen from x = -0.9 to where the near wall (y = 0.5, x 0.2 to 0.6)
    begins to hide it, about x = 0.5; it is continued along itself, towards +x, in cells no beam
    swept. Where the far wall ends in plain view, or what goes behind is a stub too short to be
    a wall, nothing is continued there.
    """
    near = [0.2, 0.5, 0.6, 0.5]
    problem = problem_among([[-1.0, 1.2, 0.9, 1.2], near])
    points = wall_continuations(problem, length_m=1.0)
    behind = points[points[:, 0] > 0.4]
    assert len(behind) >= 20
    assert behind[:, 1] == pytest.approx(1.175, abs=0.03)  # on the wall's face, straight on
    assert behind[:, 0].min() < 0.6 and behind[:, 0].max() > 1.3
    cells = problem.grid.cell_of(behind)
    inside = problem.grid.contains(cells)
    assert not problem.sensed[cells[inside][:, 0], cells[inside][:, 1]].any()
    # The far wall ends at x = 0, the beams beside its end see past it: nothing goes on there.
    ended = wall_continuations(problem_among([[-1.0, 1.2, 0.0, 1.2], near]), length_m=1.0)
    assert not (ended[:, 0] > -0.1).any()
    # A 0.12 m stub half behind the near wall: too short to tell a wall's direction.
    stub = wall_continuations(problem_among([[0.4, 1.2, 0.52, 1.2], near]), length_m=1.0)
    assert len(stub) == 0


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
