"""Route evolution: loops removed, straight moves, the GA, the two modes, never a sensed wall."""

import math

import numpy as np
import pytest

from ehpf_ros.evaluation.shortest_path import min_clearance, NoPathError, shortest_path
from ehpf_ros.learning.evolution import Attempt, evolve_route, NoSafeRouteError, path_length
from ehpf_ros.learning.routes import (EvolutionSettings, Mode, remove_loops, resample,
                                      route_is_safe, RouteCostModel, shortcut)
from ehpf_ros.learning.sensed_map import CellState, SensedMap
from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import load_world, parse_world, point_segment_distance

RADIUS = 0.2  # [m]
FAST = EvolutionSettings(generations=10)  # property tests: the GA's effect is tested apart
SCAN_STEP_M = 0.3  # [m] between the scans of a synthetic attempt
LONG_WAY = np.array([[8.75, 7.9], [7.6, 8.3], [6.4, 8.6], [7.4, 8.2], [8.5, 7.2],
                     [8.7, 5.6], [8.6, 4.4], [6.5, 2.8], [3.4, 0.4], [2.4, 0.4],
                     [1.01, 1.35]])  # two_walls attempt 1: a dead end, then the long way


def make_world(walls, start=(1.0, 1.0, 0.0), goal=(9.0, 9.0), bounds=(0.0, 0.0, 10.0, 10.0)):
    """Build a test world with the given interior walls."""
    return parse_world({
        'name': 'test', 'bounds': list(bounds), 'wall_thickness': 0.1,
        'walls': [list(w) for w in walls], 'robot': {'radius': RADIUS},
        'start': list(start), 'goal': list(goal),
        'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360}})


def scan_along(world, sensed, path):
    """Scan every SCAN_STEP_M along a path with the analytic lidar; return all hit points."""
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    angles = beam_angles(world.sensor)
    hits = []
    for xy in resample(path, SCAN_STEP_M):
        ranges = cast_rays(xy, angles, walls, world.sensor.range_m)
        sensed.add_scan(xy, angles, ranges, world.sensor.range_m)
        hit = np.isfinite(ranges)
        hits.append(xy + ranges[hit, None] * np.column_stack([np.cos(angles[hit]),
                                                              np.sin(angles[hit])]))
    return np.vstack(hits)


def dense(route, step=0.005):
    """Return points along a polyline at most ``step`` apart."""
    return resample(route, step)


# --- the deterministic steps ---------------------------------------------------------------

def test_back_and_forth_moves_and_repeats_collapse():
    out_and_back = np.array([[0, 0], [1, 0], [1, 0], [2, 0], [3, 0], [2, 0], [1, 0], [1, 1],
                             [1, 2]], dtype=float)
    assert remove_loops(out_and_back, 0.1).tolist() == [[0, 0], [1, 0], [1, 1], [1, 2]]
    loop = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 1], [1.02, 0.04], [1, -1], [1, -2]])
    assert remove_loops(loop, 0.1).tolist() == [[0, 0], [1.02, 0.04], [1, -1], [1, -2]]
    straight = np.column_stack([np.linspace(0, 5, 11), np.zeros(11)])
    assert np.array_equal(remove_loops(straight, 0.1), straight)


def test_remove_loops_on_a_dense_path_that_circles_once():
    t = np.linspace(0.0, 2.0 * math.pi, 200)
    circle = np.column_stack([2.0 + np.cos(t - math.pi / 2) * 0.0 + np.sin(t),
                              1.0 - np.cos(t)])  # starts and ends at (2, 0)
    path = np.vstack([np.column_stack([np.linspace(0, 2, 21), np.zeros(21)]), circle,
                      np.column_stack([np.linspace(2, 4, 21), np.zeros(21)])])
    cleaned = remove_loops(path, 0.05)
    assert path_length(path) > 4.0 + 2 * math.pi - 0.01
    assert path_length(cleaned) == pytest.approx(4.0, abs=0.02)
    assert np.abs(cleaned[:, 1]).max() < 0.05


def test_shortcut_straightens_a_zigzag_in_free_space_but_not_through_a_wall():
    sensed = SensedMap.covering((0.0, 0.0, 6.0, 4.0))
    sensed.state[:] = CellState.FREE
    model = RouteCostModel(sensed, RADIUS, 0.06, Mode.CONSERVATIVE, EvolutionSettings())
    zigzag = np.array([[0.5, 2.0], [1.5, 3.0], [2.5, 1.0], [3.5, 3.0], [5.5, 2.0]])
    assert shortcut(zigzag, model).tolist() == [[0.5, 2.0], [5.5, 2.0]]
    # A wall across the middle (x = 3, y from 1.2 up): the route must keep the low corner.
    wall = np.abs(sensed.grid.centres()[..., 0] - 3.0) < 0.03
    wall &= sensed.grid.centres()[..., 1] > 1.2
    sensed.state[wall] = CellState.OCCUPIED
    model = RouteCostModel(sensed, RADIUS, 0.06, Mode.CONSERVATIVE, EvolutionSettings())
    around = np.array([[0.5, 2.0], [1.5, 1.5], [3.0, 0.7], [4.5, 1.5], [5.5, 2.0]])
    route = shortcut(around, model)
    assert 2 < len(route) < len(around)
    assert path_length(route) < path_length(around)
    assert route_is_safe(route, sensed, RADIUS, Mode.CONSERVATIVE)


def test_route_is_safe_refuses_sensed_walls_and_in_conservative_mode_unknown_space():
    sensed = SensedMap.covering((0.0, 0.0, 6.0, 4.0))
    sensed.state[:, :60] = CellState.FREE  # x < 3 seen, the rest unknown
    sensed.state[20:60, 40] = CellState.OCCUPIED  # a wall at x = 2.025, y 1 .. 3
    across = np.array([[1.0, 2.0], [2.8, 2.0]])
    beside = np.array([[1.0, 0.5], [2.8, 0.5]])
    into_unknown = np.array([[1.0, 0.5], [4.5, 0.5]])
    assert not route_is_safe(across, sensed, RADIUS, Mode.EXPLORE)
    assert route_is_safe(beside, sensed, RADIUS, Mode.CONSERVATIVE)
    assert route_is_safe(into_unknown, sensed, RADIUS, Mode.EXPLORE)
    assert not route_is_safe(into_unknown, sensed, RADIUS, Mode.CONSERVATIVE)
    # Its edge 2 cm from the wall midway (an end may be that close: the robot stands there).
    grazing = np.array([[1.0, 0.5], [2.025 - RADIUS - 0.02, 2.0], [1.0, 3.5]])
    assert not route_is_safe(grazing, sensed, RADIUS, Mode.EXPLORE)
    assert not route_is_safe(np.array([[1.0, 0.5]]), sensed, RADIUS, Mode.EXPLORE)
    assert not route_is_safe(np.array([[1.0, 0.5], [np.nan, 1.0]]), sensed, RADIUS, 'explore')


def test_settings_follow_the_paper_and_mode_parses():
    settings = EvolutionSettings()
    assert (settings.population, settings.crossover_probability) == (50, 0.7)
    assert settings.mutation_rate_per_bit == 0.001
    assert settings.gene_mutation_probability == pytest.approx(1 - 0.999 ** 16)
    assert Mode.parse(' Explore ') is Mode.EXPLORE and Mode.parse(Mode.CONSERVATIVE) is (
        Mode.CONSERVATIVE)
    with pytest.raises(ValueError, match='conservative'):
        Mode.parse('reckless')


# --- the modes -----------------------------------------------------------------------------

def detour_map():
    """
    Return a 10 m x 10 m map with a wall at x = 5 from y = 1.5 to near the top.

    Everything is seen except the band y < 2 round the wall's lower end: the known way round is
    far up, the short way (through the unknown band) is not known.
    """
    sensed = SensedMap.covering((0.0, 0.0, 10.0, 10.0))
    centres = sensed.grid.centres()
    sensed.state[:] = CellState.FREE
    sensed.state[centres[..., 1] < 2.0] = CellState.UNKNOWN
    wall = point_segment_distance(centres.reshape(-1, 2),
                                  np.array([[5.0, 1.5, 5.0, 8.8]])).reshape(sensed.grid.shape)
    sensed.state[(wall <= 0.05) & (centres[..., 1] >= 2.0)] = CellState.OCCUPIED
    return sensed


def test_explore_takes_the_short_unknown_side_and_conservative_the_long_known_one():
    sensed = detour_map()
    start, goal = (3.0, 3.0), (7.0, 3.0)
    explore = evolve_route([], sensed, start, goal, RADIUS, Mode.EXPLORE, seed=1, settings=FAST)
    careful = evolve_route([], sensed, start, goal, RADIUS, Mode.CONSERVATIVE, seed=1,
                           settings=FAST)
    assert explore.crosses_unknown_m > 0.5
    assert explore.via_points[:, 1].min() < 2.0 - RADIUS  # under the wall's sensed end
    assert explore.length_m < 5.5
    assert careful.crosses_unknown_m == 0.0
    assert careful.via_points[:, 1].max() > 8.8  # over the wall's top end
    assert careful.length_m > 2 * math.hypot(2.0, 6.0)
    assert route_is_safe(explore.via_points, sensed, RADIUS, Mode.EXPLORE)
    assert route_is_safe(careful.via_points, sensed, RADIUS, Mode.CONSERVATIVE)


def test_conservative_never_longer_than_the_last_attempt_and_ga_keeps_the_best():
    world = make_world([(5.0, 0.0, 5.0, 6.0), (2.0, 7.5, 8.0, 7.5)], start=(2.0, 2.0, 0.0),
                       goal=(8.0, 2.0))
    driven = np.array([[2.0, 2.0], [3.0, 5.0], [3.5, 6.7], [5.0, 6.8], [6.5, 6.7], [7.0, 5.0],
                       [8.0, 2.0]])
    sensed = SensedMap.for_world(world)
    scan_along(world, sensed, driven)
    stuck = Attempt(driven[1:2], np.array([[2.0, 2.0], [2.2, 2.5]]), reached_goal=False)
    attempts = [Attempt(driven[1:-1], resample(driven, 0.05)), stuck]
    previous = path_length(driven)  # the last attempt that reached the goal
    zero = evolve_route(attempts, sensed, driven[0], driven[-1], RADIUS, Mode.CONSERVATIVE,
                        seed=3, settings=EvolutionSettings(generations=0))
    evolved = evolve_route(attempts, sensed, driven[0], driven[-1], RADIUS, Mode.CONSERVATIVE,
                           seed=3, settings=EvolutionSettings(generations=30))
    assert evolved.length_m <= previous
    assert evolved.cost <= zero.cost
    assert evolved.length_m < previous - 1.0  # the corners were cut
    assert evolved.crosses_unknown_m == 0.0
    assert min_clearance(world, evolved.via_points) > 0.05


def test_the_route_followed_is_kept_unless_the_new_one_is_clearly_better():
    """
    Keep a previous route that is still safe (figures recomputed) unless clearly beaten.

    A marginal gain is not worth a change; a clear gain or a sensed wall across the old route is.
    """
    sensed = detour_map()
    start, goal = (3.0, 3.0), (7.0, 3.0)
    fresh = evolve_route([], sensed, start, goal, RADIUS, Mode.CONSERVATIVE, seed=1,
                         settings=FAST)
    # The same route nudged sideways: a few centimetres longer, still safe.
    nudged = fresh.via_points.copy()
    nudged[1:-1, 0] += 0.01
    previous = evolve_route([], sensed, start, goal, RADIUS, Mode.CONSERVATIVE, seed=1,
                            settings=FAST)
    previous = type(previous)(nudged, previous.length_m, previous.cost, 0.0)
    kept = evolve_route([], sensed, start, goal, RADIUS, Mode.CONSERVATIVE, seed=1,
                        settings=FAST, previous=previous)
    assert np.array_equal(kept.via_points, nudged)
    assert kept.length_m == pytest.approx(path_length(nudged))
    # A long detour as the previous route: the new, clearly shorter route replaces it.
    a, b = fresh.via_points[0], fresh.via_points[1]
    normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
    detour = np.vstack([a, (a + b) / 2 + 0.5 * normal, fresh.via_points[1:]])
    assert route_is_safe(detour, sensed, RADIUS, Mode.CONSERVATIVE)
    long_previous = type(fresh)(detour, path_length(detour), math.inf, 0.0)
    replaced = evolve_route([], sensed, start, goal, RADIUS, Mode.CONSERVATIVE, seed=1,
                            settings=FAST, previous=long_previous)
    assert np.array_equal(replaced.via_points, fresh.via_points)
    # A previous route straight through the sensed wall is never kept.
    through = type(fresh)(np.array([start, goal]), 4.0, 4.0, 0.0)
    assert not route_is_safe(through.via_points, sensed, RADIUS, Mode.EXPLORE)
    safe = evolve_route([], sensed, start, goal, RADIUS, Mode.EXPLORE, seed=1, settings=FAST,
                        previous=through)
    assert not np.array_equal(safe.via_points, through.via_points)
    assert route_is_safe(safe.via_points, sensed, RADIUS, Mode.EXPLORE)


def test_a_fixed_seed_gives_the_same_route_and_leaves_global_random_alone():
    import random
    sensed = detour_map()
    random.seed(99)
    before = random.random()
    random.seed(99)
    first = evolve_route([], sensed, (3.0, 3.0), (7.0, 3.0), RADIUS, seed=5, settings=FAST)
    second = evolve_route([], sensed, (3.0, 3.0), (7.0, 3.0), RADIUS, seed=5, settings=FAST)
    assert random.random() == before
    assert first == second
    assert np.array_equal(first.via_points, second.via_points)


def test_the_route_does_not_depend_on_draws_from_the_module_level_random(monkeypatch):
    """Another thread drawing from ``random`` while the GA runs does not change the route."""
    import random
    sensed = detour_map()
    quiet = evolve_route([], sensed, (3.0, 3.0), (7.0, 3.0), RADIUS, seed=5, settings=FAST)
    figures = RouteCostModel.figures

    def drawing_figures(self, route):
        random.random()  # as a thread beside it would, once per route priced
        return figures(self, route)

    monkeypatch.setattr(RouteCostModel, 'figures', drawing_figures)
    drawn = evolve_route([], sensed, (3.0, 3.0), (7.0, 3.0), RADIUS, seed=5, settings=FAST)
    assert np.array_equal(drawn.via_points, quiet.via_points)


def test_no_route_in_conservative_mode_on_an_unseen_map_raises():
    sensed = SensedMap.covering((0.0, 0.0, 5.0, 5.0))
    with pytest.raises(NoSafeRouteError, match='conservative'):
        evolve_route([], sensed, (1.0, 1.0), (4.0, 4.0), RADIUS, Mode.CONSERVATIVE,
                     settings=FAST)
    route = evolve_route([], sensed, (1.0, 1.0), (4.0, 4.0), RADIUS, Mode.EXPLORE,
                         settings=FAST)
    assert route.length_m == pytest.approx(math.hypot(3.0, 3.0), rel=1e-6)
    assert route.crosses_unknown_m == pytest.approx(route.length_m, abs=0.06)


# --- property tests over random sensed maps ---------------------------------------------------

@pytest.mark.parametrize('seed', range(3))
def test_the_cost_model_forbids_exactly_the_samples_within_the_hard_margin(seed):
    """Its shortcut through the cells' centre distances decides as the exact distance does."""
    rng = np.random.default_rng(seed)
    world = make_world([[3.0, 2.0, 3.0, 8.0], [5.0, 5.0, 8.5, 6.5], [6.0, 1.0, 7.0, 3.5]])
    sensed = SensedMap.for_world(world)
    hits = scan_along(world, sensed, np.array([[1.0, 1.0], [2.0, 8.5], [9.0, 9.0], [8.0, 1.0]]))
    hard = 0.06
    limit = RADIUS + hard
    model = RouteCostModel(sensed, RADIUS, hard, Mode.EXPLORE, EvolutionSettings())
    # Points about the limit from sensed returns, where a bound of the wrong size would err.
    near = hits[rng.integers(len(hits), size=8000)]
    bearing = rng.uniform(0.0, 2.0 * math.pi, size=len(near))
    reach = limit + rng.uniform(-0.05, 0.05, size=len(near))
    points = near + reach[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])
    points = np.vstack([points, rng.uniform(-0.5, 10.5, size=(2000, 2))])
    _, feasible = model.segment_cost(points, points)
    cells = sensed.grid.cell_of(points)
    inside = sensed.grid.contains(cells)
    distance = sensed.distance_at(points)
    assert np.array_equal(feasible, inside & (distance > limit))
    # Samples about the limit, where the cells' centres leave the answer undecided, were tried
    # on both sides of it.
    undecided = np.abs(distance - limit) < sensed.grid.resolution * math.sqrt(0.5)
    assert np.count_nonzero(undecided & feasible) > 100
    assert np.count_nonzero(undecided & ~feasible) > 100


@pytest.mark.parametrize('seed', range(6))
def test_routes_on_random_sensed_maps_never_cross_a_sensed_obstacle(seed):
    rng = np.random.default_rng(seed)
    for _ in range(50):
        centres = rng.uniform(2.0, 8.0, size=(4, 2))
        angles = rng.uniform(0.0, math.pi, size=4)
        half = rng.uniform(0.6, 1.6, size=(4, 1))
        ends = np.column_stack([np.cos(angles), np.sin(angles)]) * half
        walls = np.hstack([centres - ends, centres + ends])
        try:
            world = make_world(walls.tolist())
            reference = shortest_path(world, extra_clearance_m=0.15)
        except (ValueError, NoPathError):
            continue
        break
    # Attempt 1: the reference path with a detour out and back in the middle.
    path = resample(reference.path, 0.1)
    middle = len(path) // 2
    out = path[middle] + rng.normal(0.0, 0.4, size=2)
    wander = np.vstack([path[:middle], out, path[middle:]])
    if min_clearance(world, wander) < 0.1:
        wander = path
    sensed = SensedMap.for_world(world)
    hits = scan_along(world, sensed, wander)
    attempts = [Attempt(wander[::10], wander)]
    start, goal = wander[0], wander[-1]
    for mode in (Mode.CONSERVATIVE, Mode.EXPLORE):
        route = evolve_route(attempts, sensed, start, goal, RADIUS, mode, seed, FAST)
        points = dense(route.via_points)
        nearest_hit = np.min(np.linalg.norm(points[:, None, :] - hits[None, ::3, :], axis=-1),
                             axis=1)
        assert nearest_hit.min() > RADIUS + 0.01, mode
        assert route_is_safe(route.via_points, sensed, RADIUS, mode)
        if mode is Mode.CONSERVATIVE:
            states = sensed.state_at(points[5:-5])
            assert np.all(states == CellState.FREE)
            assert route.crosses_unknown_m == 0.0
            assert route.length_m <= path_length(wander) + 1e-9
            assert min_clearance(world, route.via_points) > 0.0


@pytest.mark.parametrize('offset', np.arange(8) * 0.00625)  # [m] the gap against the cells
def test_a_narrow_way_driven_at_little_more_than_the_hard_margin_evolves_into_a_route(offset):
    """
    A gap 2 (r + 0.07) m wide, driven through its middle: the route keeps to it, in both modes.

    The clearance is measured to the returns, not to the centres of their cells, which lie up
    to half a cell diagonal (3.5 cm) nearer: where the gap lies on the cells so, measured to
    the centres its middle was within the hard margin (0.06 m) and no route was found.
    """
    x, clearance = 5.0 + offset, 0.07
    gap = 2.0 * (RADIUS + clearance)
    world = make_world([[0.0, 5.0, x - gap / 2 - 0.05, 5.0], [x + gap / 2 + 0.05, 5.0, 10.0, 5.0]],
                       start=(x, 3.0, math.pi / 2), goal=(x, 7.0))
    path = np.column_stack([np.full(41, x), np.linspace(3.0, 7.0, 41)])
    assert min_clearance(world, path) == pytest.approx(clearance)
    sensed = SensedMap.for_world(world)
    scan_along(world, sensed, path)
    for mode in (Mode.EXPLORE, Mode.CONSERVATIVE):
        route = evolve_route([Attempt(path[::10], path)], sensed, path[0], path[-1], RADIUS,
                             mode, 0, FAST)
        assert route.length_m == pytest.approx(4.0, abs=1e-3), mode
        assert route.hard_margin_m == 0.06, mode  # the hard margin: no narrow way needed
        assert min_clearance(world, route.via_points) > clearance - 0.005, mode
        assert route_is_safe(route.via_points, sensed, RADIUS, mode)


def narrow_gap(clearance):
    """Return a wall with a gap 2 (r + clearance) wide across a 10 m world, and a straight path."""
    x, gap = 5.0, 2.0 * (RADIUS + clearance)
    world = make_world([[0.0, 5.0, x - gap / 2 - 0.05, 5.0], [x + gap / 2 + 0.05, 5.0, 10.0, 5.0]],
                       start=(x, 3.0, math.pi / 2), goal=(x, 7.0))
    path = np.column_stack([np.full(41, x), np.linspace(3.0, 7.0, 41)])
    sensed = SensedMap.for_world(world)
    scan_along(world, sensed, path)
    return world, path, sensed


def test_a_way_driven_narrower_than_the_hard_margin_is_kept_down_to_the_check_margin():
    """0.055 m driven (hard 0.06, check 0.05): a route that keeps it; 0.045 m driven: none."""
    world, path, sensed = narrow_gap(0.055)
    route = evolve_route([Attempt(path[::10], path)], sensed, path[0], path[-1], RADIUS,
                         Mode.CONSERVATIVE, 0, FAST)
    assert route.length_m == pytest.approx(4.0, abs=1e-3)
    assert min_clearance(world, route.via_points) > 0.055 - 0.006
    assert 0.05 <= route.hard_margin_m < 0.055  # what it drove, less the slack
    assert route_is_safe(route.via_points, sensed, RADIUS, Mode.CONSERVATIVE, 0.05)
    world, path, sensed = narrow_gap(0.045)
    with pytest.raises(NoSafeRouteError, match='0 of 2 seed routes feasible at 0.060 m'):
        evolve_route([Attempt(path[::10], path)], sensed, path[0], path[-1], RADIUS,
                     Mode.CONSERVATIVE, 0, FAST)
    # A user's check margin is the floor: at 0.03 m the 0.045 m way is kept.
    route = evolve_route([Attempt(path[::10], path)], sensed, path[0], path[-1], RADIUS,
                         Mode.CONSERVATIVE, 0, EvolutionSettings(generations=10,
                                                                 check_margin_m=0.03))
    assert min_clearance(world, route.via_points) > 0.045 - 0.006


# --- the paper's world ---------------------------------------------------------------------

def test_two_walls_route_after_a_long_first_attempt_is_near_the_shortest_path():
    world = load_world('two_walls')
    sensed = SensedMap.for_world(world)
    scan_along(world, sensed, LONG_WAY)
    attempts = [Attempt(LONG_WAY[1:-1], resample(LONG_WAY, 0.05))]
    reference = shortest_path(world).length_m  # 12.12 m
    for mode in (Mode.EXPLORE, Mode.CONSERVATIVE):
        route = evolve_route(attempts, sensed, world.start[:2], world.goal, world.robot_radius_m,
                             mode, seed=2)
        assert route.length_m <= 1.03 * reference, mode
        assert route.length_m < 0.75 * path_length(LONG_WAY)
        assert min_clearance(world, route.via_points) >= 0.05
        assert route_is_safe(route.via_points, sensed, world.robot_radius_m, mode)
