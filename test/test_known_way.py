"""The known way: along proven paths and through sensed free space, and map routes."""

import numpy as np
import pytest

from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.learning.clearance import Clearance
from ehpf_ros.learning.known_way import known_way, map_route, ProvenPaths
from ehpf_ros.learning.routes import Mode, route_is_safe
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.sim.physics import Lidar, WallGeometry
from ehpf_ros.world.model import load_world, path_length, point_segment_distance


def distance_to_polyline(points, polyline):
    """Return the distance of each point to the polyline."""
    segments = np.hstack([polyline[:-1], polyline[1:]])
    return point_segment_distance(np.asarray(points, float), segments).min(axis=1)


@pytest.fixture(scope='module')
def two_walls():
    """Give the world and a proven path: round both walls 0.1 m off, a point every ~5 cm."""
    world = load_world('two_walls')
    path = shortest_path(world, extra_clearance_m=0.1).path
    dense = np.vstack([np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.05)),
                                   endpoint=False) for a, b in zip(path[:-1], path[1:])]
                      + [path[-1:]])
    return world, dense


def test_proven_paths_keep_the_shortest_first_once_each():
    """Shortest first; the same path twice is kept once; a non-finite one is refused."""
    proven = ProvenPaths()
    assert not proven and proven.best_length_m == float('inf')
    long_path = np.array([[0.0, 0.0], [0.0, 3.0], [4.0, 3.0]])
    short_path = np.array([[0.0, 0.0], [4.0, 3.0]])
    assert proven.add(long_path) and proven.add(short_path) and proven.add(short_path)
    assert len(proven.paths) == 2 and proven.best_length_m == pytest.approx(5.0)
    assert not proven.add([[0.0, 0.0], [np.nan, 1.0]])
    assert not proven.add([[1.0, 1.0]])


def test_on_an_empty_map_the_known_way_is_the_proven_path(two_walls):
    """Nothing sensed (a restarted planner): the way follows the proven path, no shortcut."""
    world, proven = two_walls
    sensed = SensedMap.for_world(world)
    way = known_way(sensed, Clearance(world.robot_radius_m), world.start[:2], world.goal,
                    [proven])
    assert way is not None
    assert path_length(way) == pytest.approx(path_length(proven), rel=0.01)
    assert distance_to_polyline(way, proven).max() < 0.01


def test_the_known_way_goes_back_along_this_attempts_path(two_walls):
    """A detour driven this attempt (a dead end, unknown around it) leads back, then on."""
    world, proven = two_walls
    sensed = SensedMap.for_world(world)
    junction = proven[40]
    dead_end = np.array([junction, junction + [0.0, 1.0], junction + [1.0, 1.0]])
    driven = np.vstack([proven[:41], np.linspace(dead_end[0], dead_end[1], 20)[1:],
                        np.linspace(dead_end[1], dead_end[2], 20)[1:]])
    way = known_way(sensed, Clearance(world.robot_radius_m), driven[-1], world.goal, [proven],
                    driven)
    back = path_length(dead_end)
    assert path_length(way) == pytest.approx(back + path_length(proven[40:]), rel=0.01)
    assert distance_to_polyline(way[:5], dead_end).max() < 0.01


def test_with_the_scans_the_known_way_cuts_across_sensed_free_space(two_walls):
    """A proven path with a detour, scanned: chords cut the detour, and stay off the walls."""
    world, shortest = two_walls
    detour = np.array([shortest[0], [8.0, 9.0], shortest[len(shortest) // 6]])
    proven = np.vstack([np.linspace(detour[0], detour[1], 30, endpoint=False),
                        np.linspace(detour[1], detour[2], 60, endpoint=False),
                        shortest[len(shortest) // 6:]])
    extra = path_length(proven) - path_length(shortest)
    assert extra > 0.8 and min_clearance(world, proven) > 0.05
    sensed = SensedMap.for_world(world)
    lidar = Lidar(world.sensor, WallGeometry.of(world.segments(), world.wall_thickness_m / 2))
    for x, y in proven[::4]:
        sensed.add_scan((x, y), lidar.angles, lidar.scan((x, y, 0.0)), world.sensor.range_m)
    clearance = Clearance(world.robot_radius_m)
    way = known_way(sensed, clearance, world.start[:2], world.goal, [proven])
    assert path_length(way) < path_length(proven) - 0.8 * extra
    assert min_clearance(world, way) > 0.05
    # Made of chords the map allows and stretches of the proven path, nothing else.
    assert route_is_safe(way, sensed, world.robot_radius_m, Mode.CONSERVATIVE,
                         clearance.check_margin_m)


def test_a_wall_put_up_across_a_proven_path_ends_the_known_way_through_it(two_walls):
    """A wall seen across the proven path: no known way along it; round the wall end instead."""
    world, proven = two_walls
    middle = proven[len(proven) // 2]
    sensed = SensedMap.for_world(world)
    clearance = Clearance(world.robot_radius_m)
    before = known_way(sensed, clearance, world.start[:2], world.goal, [proven])
    # A short wall across the path at its middle, scanned from the path just before it.
    heading = proven[len(proven) // 2 + 1] - proven[len(proven) // 2 - 1]
    across = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
    wall = np.hstack([middle - 0.6 * across, middle + 0.6 * across])
    walls = WallGeometry.of(np.vstack([world.segments(), wall]), world.wall_thickness_m / 2)
    lidar = Lidar(world.sensor, walls)
    for x, y in proven[len(proven) // 2 - 12:len(proven) // 2 - 4:2]:
        sensed.add_scan((x, y), lidar.angles, lidar.scan((x, y, 0.0)), world.sensor.range_m)
    after = known_way(sensed, clearance, world.start[:2], world.goal, [proven])
    assert distance_to_polyline([middle], before)[0] < 0.01
    # The way now keeps the robot off the new wall, or there is none.
    if after is not None:
        samples = np.vstack([np.linspace(a, b, 50) for a, b in zip(after[:-1], after[1:])])
        assert point_segment_distance(samples, wall.reshape(1, 4)).min() \
            > world.robot_radius_m + world.wall_thickness_m / 2 - 0.05


def test_map_routes_cross_unknown_space_only_in_explore_mode():
    """On an empty map a route exists through unknown space in EXPLORE, none in CONSERVATIVE."""
    world = load_world('two_walls')
    sensed = SensedMap.covering(world.bounds)
    clearance = Clearance(world.robot_radius_m)
    route = map_route(sensed, clearance, world.start[:2], world.goal, Mode.EXPLORE)
    assert route is not None
    assert path_length(route) == pytest.approx(
        np.linalg.norm(np.subtract(world.goal, world.start[:2])), rel=0.02)
    assert map_route(sensed, clearance, world.start[:2], world.goal, Mode.CONSERVATIVE) is None


def test_no_known_way_without_a_proven_path_or_sensed_space():
    """Nothing proven, nothing sensed: None, not a guess."""
    world = load_world('two_walls')
    sensed = SensedMap.for_world(world)
    assert known_way(sensed, Clearance(world.robot_radius_m), world.start[:2], world.goal,
                     []) is None


def test_clearance_refuses_a_check_stricter_than_planning():
    """A check margin above the hard margin would refuse routes planned at the hard margin."""
    with pytest.raises(ValueError, match='check margin'):
        Clearance(0.2, hard_margin_m=0.05, check_margin_m=0.06)
    with pytest.raises(ValueError, match='radius'):
        Clearance(0.0)
