"""The disk robot's shortest path: bounded by a fine grid, collision-free; the measures."""

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ehpf_ros.evaluation.shortest_path import (min_clearance, NoPathError,
                                               segment_segment_distance, shortest_path,
                                               wall_shapes)
from ehpf_ros.world.grid import world_grid
from ehpf_ros.world.model import load_world, parse_world, path_length, point_segment_distance

GRID_RESOLUTION = 0.05  # [m/cell] of the reference grid planner
OCTILE_EXCESS = 1.0 / math.cos(math.pi / 8)  # an 8-connected path is at most this much longer


def make_world(walls, start=(1.0, 1.0, 0.0), goal=(9.0, 9.0)):
    """Build a 10 m x 10 m test world with the given interior walls."""
    return parse_world({
        'name': 'test', 'bounds': [0.0, 0.0, 10.0, 10.0], 'wall_thickness': 0.1,
        'walls': [list(w) for w in walls], 'robot': {'radius': 0.2},
        'start': list(start), 'goal': list(goal),
        'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360}})


def densify(path, step=0.002):
    """Return points along a polyline no farther apart than ``step`` [m]."""
    pieces = [np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1))
              for a, b in zip(path[:-1], path[1:])]
    return np.vstack(pieces)


def grid_path_length(world):
    """Return the 8-connected Dijkstra length [m] over the inflated world grid, cell to cell."""
    grid = world_grid(world, GRID_RESOLUTION, inflate_by_robot=True)
    rows, cols = grid.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    sources, targets, weights = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        # Cell (r, c) and its neighbour (r + dr, c + dc), both inside the grid.
        here = (slice(0, rows - dr), slice(max(0, -dc), cols - max(0, dc)))
        there = (slice(dr, rows), slice(max(0, dc), cols + min(0, dc)))
        a, b = grid.free[here], grid.free[there]
        ia, ib = index[here], index[there]
        both = a & b
        sources.append(ia[both])
        targets.append(ib[both])
        weights.append(np.full(both.sum(), math.hypot(dr, dc) * grid.resolution))
    graph = csr_matrix((np.concatenate(weights), (np.concatenate(sources),
                                                  np.concatenate(targets))),
                       shape=(rows * cols, rows * cols))
    (sr, sc), (gr, gc) = grid.cell_of(np.array([world.start[:2], world.goal]))
    distance = dijkstra(graph, directed=False, indices=index[sr, sc])
    return float(distance[index[gr, gc]])


def assert_collision_free(world, path):
    """Check by dense sampling that the disk never comes closer than its radius to a wall."""
    clearance = world.clearance(densify(path))
    assert clearance.min() >= world.robot_radius_m - 1e-6


def test_two_walls_lies_between_straight_line_and_grid_path():
    """two_walls: longer than the 10.14 m straight line, shorter than the fine-grid path."""
    world = load_world('two_walls')
    result = shortest_path(world)
    straight = math.dist(world.start[:2], world.goal)
    grid = grid_path_length(world)
    assert straight == pytest.approx(10.14, abs=0.01)
    assert straight < result.length_m < grid + 2 * GRID_RESOLUTION
    assert result.length_m > grid / OCTILE_EXCESS
    assert result.length_m == pytest.approx(12.12, abs=0.02)
    assert result.length_m == pytest.approx(path_length(result.path), rel=1e-12)
    np.testing.assert_allclose(result.path[0], world.start[:2])
    np.testing.assert_allclose(result.path[-1], world.goal)
    assert_collision_free(world, result.path)
    # It wraps around the walls: the closest approach is the radius, not more.
    assert min_clearance(world, result.path) == pytest.approx(0.0, abs=1e-3)


def test_house_path_is_at_least_one_and_a_half_straight_lines():
    """House: the detour through room_2 and the corridor is >= 1.5 x the straight line."""
    world = load_world('house')
    result = shortest_path(world)
    straight = math.dist(world.start[:2], world.goal)
    ratio = result.length_m / straight
    print(f'house: shortest path {result.length_m:.3f} m, straight line {straight:.3f} m, '
          f'ratio {ratio:.3f}')
    assert ratio >= 1.5
    assert result.length_m == pytest.approx(11.88, abs=0.02)
    grid = grid_path_length(world)
    assert grid / OCTILE_EXCESS < result.length_m < grid + 2 * GRID_RESOLUTION
    assert_collision_free(world, result.path)
    # The route passes room_2's door (x 5.6 .. 6.5 on y = 5) and the kitchen's (x 4.1 .. 5.0).
    crossing = result.path[np.argmin(np.abs(result.path[:, 1] - 5.0))]
    assert 5.6 < crossing[0] < 6.5


def test_free_straight_line_is_the_path():
    """With the line of sight clear, the path is the straight segment from start to goal."""
    world = make_world([[6.0, 1.0, 9.0, 4.0]])
    result = shortest_path(world)
    assert len(result.path) == 2
    assert result.length_m == pytest.approx(math.hypot(8.0, 8.0), rel=1e-12)


def test_single_wall_detour_is_exact():
    """A wall across the diagonal: the path bends around one cap, as long as the exact detour."""
    world = make_world([[3.0, 7.0, 7.0, 3.0]], start=(3.0, 3.0, 0.0), goal=(7.0, 7.0))
    result = shortest_path(world)
    # Exact: tangents from start and goal to the circle of radius 0.25 about the end (7, 3)
    # (by symmetry either end), plus the arc between the tangent points.
    r = 0.25
    centre = np.array([7.0, 3.0])
    d = np.linalg.norm(centre - np.array([3.0, 3.0]))
    tangent = math.sqrt(d * d - r * r)
    # Seen from the centre the start lies at 180 deg, the goal at 90 deg and the wall at 135 deg,
    # so the path sweeps the other way round, 270 deg, less acos(r / d) at each tangent.
    arc = r * (1.5 * math.pi - 2 * math.acos(r / d))
    exact = 2 * tangent + arc
    assert result.length_m == pytest.approx(exact, abs=2e-3)
    assert result.length_m >= exact
    assert_collision_free(world, result.path)


def test_detour_round_a_post_is_the_exact_tangents_and_arc():
    """A post of radius 0.5 between start and goal: two tangents and the arc between them."""
    world = parse_world({
        'name': 'post', 'bounds': [0.0, 0.0, 10.0, 10.0], 'wall_thickness': 0.1, 'walls': [],
        'circles': [[5.0, 5.0, 0.5]], 'robot': {'radius': 0.2}, 'start': [2.0, 5.0, 0.0],
        'goal': [8.0, 5.0], 'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360}})
    result = shortest_path(world)
    r, d = 0.5 + 0.2, 3.0  # inflated radius, start and goal to the centre [m]
    exact = 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))
    assert exact > 6.0 + 0.1  # a real detour
    assert result.length_m == pytest.approx(exact, abs=2e-3)
    assert result.length_m >= exact
    assert min_clearance(world, result.path) == pytest.approx(0.0, abs=1e-3)
    assert_collision_free(world, result.path)


def test_wall_shapes_are_lines_and_points_for_posts():
    """A wall is a line string; a post (ends that coincide) a point, so that buffers are round."""
    shapes = wall_shapes(np.array([[0.0, 0.0, 1.0, 0.0], [2.0, 2.0, 2.0, 2.0]]))
    assert [shape.geom_type for shape in shapes] == ['LineString', 'Point']


def test_blocked_world_raises_no_path_error():
    """A wall from border to border separates start and goal: NoPathError says so."""
    world = make_world([[0.0, 5.0, 10.0, 5.0]])
    with pytest.raises(NoPathError, match='cannot be reached'):
        shortest_path(world)
    assert issubclass(NoPathError, ValueError)


def test_gap_narrower_than_the_robot_raises_and_wide_gap_passes():
    """A gap of 2 r + t - 1 cm blocks the disk; 2 r + t + 2 cm lets it through the gap."""
    narrow = make_world([[0.0, 5.0, 4.0, 5.0], [4.49, 5.0, 10.0, 5.0]])
    with pytest.raises(NoPathError):
        shortest_path(narrow)
    wide = make_world([[0.0, 5.0, 4.0, 5.0], [4.52, 5.0, 10.0, 5.0]])
    result = shortest_path(wide)
    assert_collision_free(wide, result.path)
    crossing = result.path[np.argmin(np.abs(result.path[:, 1] - 5.0))]
    assert 4.0 < crossing[0] < 4.52


def test_extra_clearance_keeps_its_distance():
    """With 5 cm extra clearance the path stays 5 cm from the walls and grows longer."""
    world = load_world('two_walls')
    plain = shortest_path(world)
    wide = shortest_path(world, extra_clearance_m=0.05)
    assert wide.length_m > plain.length_m
    assert min_clearance(world, wide.path) == pytest.approx(0.05, abs=1e-3)


def test_start_inside_inflated_walls_raises():
    """A start that the extra clearance puts inside the inflated walls raises a clear error."""
    world = make_world([], start=(0.5, 0.5, 0.0))
    with pytest.raises(NoPathError, match='start'):
        shortest_path(world, extra_clearance_m=0.5)


def test_path_length_of_known_polylines():
    """Polyline lengths: a 3-4-5 zigzag, a single point."""
    assert path_length(np.array([[0, 0], [3, 4], [3, 0]])) == pytest.approx(9.0)
    assert path_length(np.array([[1.0, 2.0]])) == 0.0


def test_min_clearance_is_exact_per_segment():
    """The clearance counts the closest approach inside a segment, not only at its vertices."""
    world = make_world([[5.0, 3.0, 5.0, 7.0]])
    # Vertices far from the wall, the segment passes 0.5 m from its end (5, 3).
    path = np.array([[1.0, 2.5], [9.0, 2.5]])
    assert min_clearance(world, path) == pytest.approx(0.5 - 0.05 - 0.2)
    # Crossing the wall gives the negative overlap of a centre on the centre line.
    crossing = np.array([[4.0, 5.0], [6.0, 5.0]])
    assert min_clearance(world, crossing) == pytest.approx(-0.25)
    # A single pose: its distance to the nearest outer wall (x = 0) surface minus the radius.
    assert min_clearance(world, np.array([[1.0, 2.5]])) == pytest.approx(1.0 - 0.25)


def test_segment_segment_distance_matches_dense_sampling():
    """Segment-to-segment distances agree with a brute-force sampling of one segment."""
    rng = np.random.default_rng(7)
    a = rng.uniform(0, 10, (20, 4))
    b = rng.uniform(0, 10, (15, 4))
    exact = segment_segment_distance(a, b)
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    for p, row in zip(a, exact):
        points = p[:2] + t * (p[2:] - p[:2])
        sampled = point_segment_distance(points, b).min(axis=0)
        np.testing.assert_allclose(row, sampled, atol=5e-3)
        assert np.all(row <= sampled + 1e-12)
    assert (exact == 0.0).sum() > 0  # some random segments cross
