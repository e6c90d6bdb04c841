"""
The exact shortest collision-free path of the disk robot, and the path measures of the reports.

The robot is a disk of radius r among walls of half-width h (each wall its own: half the wall
thickness, half a map cell, a post's radius), so its centre must stay at least ``r + h`` from
every wall centre line: the configuration-space obstacle of a wall is the segment (a post's
centre) buffered with round caps by that distance, and the outer walls shrink the free box by
``r`` plus half the world's wall thickness. The shortest path in a plane with polygonal
obstacles runs along a visibility graph whose nodes are the start, the goal and the convex
corners of the obstacles, so:

1. each inflated wall becomes a polygon that *circumscribes* its round caps (vertices pushed
   outward by ``1 / cos(half step)``), so that every chord between two of its vertices stays
   outside the true inflated region and the path found is collision-free, at most a fraction of
   a millimetre longer than the true optimum;
2. the free region is the shrunk box minus the union of those polygons;
3. the nodes are its reflex vertices (convex corners of the obstacles) plus start and goal, the
   candidate edges the pairs that are tangent at both ends (no shortest path bends elsewhere),
   kept when the free region covers them;
4. Dijkstra (``scipy.sparse.csgraph``) over that graph.

:func:`path_length` and :func:`min_clearance` are the single definitions of ``path_length_m``
and ``min_clearance_m`` that the experiment and its tests use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient

from ehpf_ros.world.model import point_segment_distance, World

QUAD_SEGS = 8  # segments per quarter circle of a round cap
SAFETY_MARGIN_M = 1e-5  # [m] added to the inflation so that float rounding never touches a wall
TURN_TOLERANCE = 1e-12  # cross products below this (in m^2) count as collinear


class NoPathError(ValueError):
    """The goal cannot be reached by the disk robot from the start."""


@dataclass(frozen=True)
class ShortestPath:
    """A shortest collision-free path: its vertices (N, 2) [m], start to goal, and its length."""

    path: np.ndarray  # (N, 2) x, y [m]
    length_m: float  # [m]


def min_clearance(world: World, path: np.ndarray) -> float:
    """
    Return the smallest distance [m] between the robot's edge and a wall surface along a path.

    Exact per path segment (segment-to-segment distances to every wall centre line, including
    the outer walls), minus half the wall thickness and the robot radius; negative when the robot
    overlaps a wall somewhere.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    walls = world.segments(include_bounds=True)
    if len(p) == 1:
        centre = point_segment_distance(p, walls)
    else:
        centre = segment_segment_distance(np.hstack([p[:-1], p[1:]]), walls)
    return float((centre - world.half_widths()).min() - world.robot_radius_m)


def segment_segment_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the (P, S) distances between P segments a and S segments b (x1, y1, x2, y2)."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    # Two segments that do not cross are closest at an end point of one of them.
    ends = np.minimum(
        np.minimum(point_segment_distance(a[:, :2], b), point_segment_distance(a[:, 2:], b)),
        np.minimum(point_segment_distance(b[:, :2], a), point_segment_distance(b[:, 2:], a)).T)
    p1, p2 = a[:, None, :2], a[:, None, 2:]
    q1, q2 = b[None, :, :2], b[None, :, 2:]
    d1, d2 = _cross(q2 - q1, p1 - q1), _cross(q2 - q1, p2 - q1)
    d3, d4 = _cross(p2 - p1, q1 - p1), _cross(p2 - p1, q2 - p1)
    crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
    return np.where(crossing, 0.0, ends)


def free_region(world: World, extra_clearance_m: float = 0.0):
    """
    Return the free configuration space of the robot centre as a shapely (Multi)Polygon.

    A conservative polygonal approximation: it lies inside the true free region, and the region
    it removes is less than 0.3 % of the inflation distance deeper than the true one.
    """
    inflation = (world.robot_radius_m + world.wall_thickness_m / 2 + extra_clearance_m
                 + SAFETY_MARGIN_M)
    xmin, ymin, xmax, ymax = world.bounds
    if xmax - xmin <= 2 * inflation or ymax - ymin <= 2 * inflation:
        return Polygon()
    inner = box(xmin + inflation, ymin + inflation, xmax - inflation, ymax - inflation)
    walls = world.segments(include_bounds=False)
    if len(walls) == 0:
        return inner
    # GEOS divides a round cap into steps of at most (pi / 2) / QUAD_SEGS; a polygon whose
    # vertices lie at inflation / cos(step / 2) has every edge outside the circle of `inflation`.
    wall_inflation = (world.robot_radius_m + world.half_widths(include_bounds=False)
                      + extra_clearance_m + SAFETY_MARGIN_M)
    circumscribed = wall_inflation / math.cos(math.pi / 4 / QUAD_SEGS)
    obstacles = shapely.union_all(shapely.buffer(wall_shapes(walls), circumscribed,
                                                 quad_segs=QUAD_SEGS))
    return inner.difference(obstacles)


def wall_shapes(segments: np.ndarray) -> np.ndarray:
    """Return shapely geometries of wall centre lines: a line, or a point where the ends meet."""
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    post = np.all(segments[:, :2] == segments[:, 2:], axis=1)
    shapes = shapely.linestrings(segments.reshape(-1, 2, 2))
    shapes[post] = shapely.points(segments[post, :2])
    return shapes


def shortest_path(world: World, extra_clearance_m: float = 0.0) -> ShortestPath:
    """
    Return the shortest collision-free path of the disk robot from start to goal.

    ``extra_clearance_m`` widens the inflation beyond radius + half the wall thickness.
    Raises :class:`NoPathError` when start or goal lie in the inflated walls or when no path
    joins them.
    """
    free = free_region(world, extra_clearance_m)
    start = np.array(world.start[:2], dtype=float)
    goal = np.array(world.goal, dtype=float)
    prepared = free
    shapely.prepare(prepared)
    for label, point in (('start', start), ('goal', goal)):
        if not shapely.covers(prepared, shapely.points(point)):
            raise NoPathError(
                f"world '{world.name}': the {label} ({point[0]:.3f}, {point[1]:.3f}) is closer "
                f'than {world.robot_radius_m + extra_clearance_m:.3f} m (robot radius + extra '
                'clearance) to a wall surface, so no collision-free path leaves it')
    if shapely.covers(prepared, shapely.linestrings([start, goal])):
        return ShortestPath(np.array([start, goal]), float(np.linalg.norm(goal - start)))

    corners, previous, following = _reflex_vertices(free)
    nodes = np.vstack([start, goal, corners])
    i, j = _tangent_pairs(nodes, previous, following)
    segments = np.stack([nodes[i], nodes[j]], axis=1)
    visible = shapely.covers(prepared, shapely.linestrings(segments))
    i, j = i[visible], j[visible]
    weights = np.linalg.norm(nodes[j] - nodes[i], axis=1)
    graph = csr_matrix((weights, (i, j)), shape=(len(nodes), len(nodes)))
    distance, predecessor = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(distance[1]):
        raise NoPathError(
            f"world '{world.name}': the goal ({goal[0]:.3f}, {goal[1]:.3f}) cannot be reached "
            f'from the start ({start[0]:.3f}, {start[1]:.3f}): the walls, inflated by the robot '
            f'radius {world.robot_radius_m} m + their half-widths + {extra_clearance_m} m, '
            'separate them')
    order = [1]
    while order[-1] != 0:
        order.append(int(predecessor[order[-1]]))
    return ShortestPath(nodes[order[::-1]], float(distance[1]))


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Return the z component of the cross product of 2-vectors along the last axis."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _reflex_vertices(free) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the reflex vertices of the free region, each with its ring neighbours.

    Returns three (K, 2) arrays: the vertex, the previous and the next vertex on its ring.
    """
    corners, previous, following = [], [], []
    for polygon in getattr(free, 'geoms', [free]):
        polygon = orient(polygon, sign=1.0)  # exterior counter-clockwise, holes clockwise
        for ring in [polygon.exterior, *polygon.interiors]:
            v = np.asarray(ring.coords)[:-1]
            if len(v) < 3:
                continue
            before, after = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
            # The free region lies left of each ring: a right turn is a reflex vertex.
            reflex = _cross(v - before, after - v) < -TURN_TOLERANCE
            corners.append(v[reflex])
            previous.append(before[reflex])
            following.append(after[reflex])
    if not corners:
        empty = np.zeros((0, 2))
        return empty, empty, empty
    return np.vstack(corners), np.vstack(previous), np.vstack(following)


def _tangent_pairs(nodes: np.ndarray, previous: np.ndarray,
                   following: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the index pairs (i < j) of nodes whose joining segment is tangent at both corners.

    Nodes 0 and 1 (start and goal) are free points and tangent to everything. A shortest path
    only bends at a corner where both ring neighbours lie on the same side of the segment.
    """
    i, j = np.triu_indices(len(nodes), k=1)
    keep = (i != 0) | (j != 1)  # the direct start-goal segment was tested already
    i, j = i[keep], j[keep]
    tangent = (_tangent_at(nodes, i, j, previous, following)
               & _tangent_at(nodes, j, i, previous, following))
    return i[tangent], j[tangent]


def _tangent_at(nodes: np.ndarray, at: np.ndarray, other: np.ndarray,
                previous: np.ndarray, following: np.ndarray) -> np.ndarray:
    """Return whether each segment nodes[at] -> nodes[other] is tangent to the corner at ``at``."""
    corner = at >= 2
    k = np.where(corner, at - 2, 0)
    if len(previous) == 0:
        return ~corner
    direction = nodes[other] - nodes[at]
    side_before = _cross(direction, previous[k] - nodes[at])
    side_after = _cross(direction, following[k] - nodes[at])
    return ~corner | (side_before * side_after >= 0)
