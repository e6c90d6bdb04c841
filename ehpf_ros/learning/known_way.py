"""
The way the robot already knows: along driven paths and through sensed free space.

Once an attempt has reached the goal, its driven path is known to be free: the robot was there.
So is every stretch the robot has driven in the current attempt. :func:`known_way` joins them
into a graph (each path's points in order, plus straight chords wherever the sensed map shows
them clear at the hard margin of :class:`ehpf_ros.learning.clearance.Clearance`) and returns the
shortest way from where the robot stands to the goal, string-pulled on the map. There is always
one while a proven path exists and the world stands still: back along this attempt's own path to
the start, then along the proven one. The planner falls back to it wherever a route is blocked
or a bet on unseen space grows too long, and measures bets against its length.

A driven stretch stays known only while the map shows nothing on it: where a return now lies
within the robot's radius of it (a door shut since, a wall put up between attempts, something
that moved there), it is dropped. Returns lie within half a cell diagonal of their cell's
centre, so a stretch the robot drove without touching a wall is never dropped for that wall.

Points are (x, y) [m] in the world frame; routes are (M, 2) arrays from start to goal.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from ehpf_ros.learning.clearance import Clearance
from ehpf_ros.learning.routes import (EvolutionSettings, grid_route, Mode, resample, route_is_safe,
                                      RouteCostModel, shortcut, smooth_corners)
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.world.model import path_length

NODE_STEP_M = 0.10  # [m] spacing of the graph's points along each known path
CHORD_M = 0.6  # [m] points of different paths (or far apart on one) this close may be joined
# [m] points of two driven paths this close are joined even where the map does not show the
# chord free: the robot stood within half of it of either end (of the 0.1 m point spacing).
TOUCH_M = 0.06
REACH_M = 3.0  # [m] the robot's position and the goal may be joined to points this close
GOAL_JOIN_M = 0.3  # [m] a proven path that ended this close to the goal reached it
SMOOTHING_CUT_M = 0.3  # [m] as the optimiser's corner cutting
SMOOTHING_PASSES = 3
# Samples along each stretch of a known path checked against the map's obstacles: its ends
# and points between no further apart than a quarter of the node spacing.
STRETCH_SAMPLES = 5


class ProvenPaths:
    """The driven paths of the attempts that reached the goal, shortest first."""

    def __init__(self):
        self.paths: list[np.ndarray] = []

    def add(self, path) -> bool:
        """Keep a driven path (N, 2) that reached the goal; False if it is not a polyline."""
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(path) < 2 or not np.all(np.isfinite(path)):
            return False
        if any(len(p) == len(path) and np.array_equal(p, path) for p in self.paths):
            return True
        self.paths.append(path)
        self.paths.sort(key=path_length)
        return True

    @property
    def best_length_m(self) -> float:
        """Return the length [m] of the shortest proven path, inf while there is none."""
        return path_length(self.paths[0]) if self.paths else float('inf')

    def __bool__(self) -> bool:
        """Whether any path is proven."""
        return bool(self.paths)


def tracking_allowance_m(sensed: SensedMap) -> float:
    """
    Return what the planner's own routes keep beyond the hard margin [m]: half a cell diagonal.

    Distances on the map are measured to the returns; this much more keeps the robot off the
    walls while pure pursuit cuts a corner of a route planned at the hard margin (without it,
    known ways string-pulled round the ends of a zig-zag corridor were driven at 2 cm, and the
    robot backed away from them and explored on).
    """
    return sensed.grid.resolution * math.sqrt(0.5)


def route_model(sensed: SensedMap, clearance: Clearance, mode: Mode, start_xy,
                goal_xy) -> RouteCostModel:
    """
    Return the cost model every route the planner plans itself is planned on.

    It keeps :func:`tracking_allowance_m` beyond the hard margin: the planner drives what it
    plans at once, unchecked by anyone else, and pure pursuit cuts the corners of what it
    follows. (The optimiser's routes are checked at the check margin only, so that they are
    not refused.)
    """
    hard = clearance.hard_margin_m + tracking_allowance_m(sensed)
    settings = EvolutionSettings(margin_m=max(clearance.route_margin_m, hard),
                                 hard_margin_m=hard)
    return RouteCostModel(sensed, clearance.radius_m, hard, Mode.parse(mode),
                          settings, endpoints=(np.asarray(start_xy, float),
                                               np.asarray(goal_xy, float)),
                          margin_m=settings.margin_m)


def pulled(path: np.ndarray, model: RouteCostModel) -> np.ndarray:
    """Return a polyline string-pulled and its corners cut where the model allows."""
    path = shortcut(path, model)
    return shortcut(smooth_corners(path, model, SMOOTHING_CUT_M, SMOOTHING_PASSES), model)


def map_route(sensed: SensedMap, clearance: Clearance, start_xy, goal_xy,
              mode: Mode) -> np.ndarray | None:
    """
    Return the cheapest route from ``start_xy`` to the goal on the sensed map, None if none.

    The cheapest cell path (:func:`ehpf_ros.learning.routes.grid_route`: unknown space priced in
    EXPLORE mode, forbidden in CONSERVATIVE; cells within the hard margin forbidden), pulled
    straight, and checked as every route is (:func:`ehpf_ros.learning.routes.route_is_safe` at
    the check margin).
    """
    start = np.asarray(start_xy, dtype=float).reshape(2)
    goal = np.asarray(goal_xy, dtype=float).reshape(2)
    model = route_model(sensed, clearance, mode, start, goal)
    cells = grid_route(model, start, goal)
    if cells is None:
        return None
    route = pulled(cells, model)
    if not route_is_safe(route, sensed, clearance.radius_m, mode, clearance.check_margin_m):
        return None
    return route


def _chains(paths) -> tuple[np.ndarray, np.ndarray]:
    """Return the resampled points of every path and the index of the path each belongs to."""
    points, owner = [], []
    for k, path in enumerate(paths):
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(path) == 0:
            continue
        sampled = resample(path, NODE_STEP_M) if len(path) > 1 else path
        points.append(sampled)
        owner.append(np.full(len(sampled), k))
    if not points:
        return np.zeros((0, 2)), np.zeros(0, dtype=int)
    return np.vstack(points), np.concatenate(owner)


def clear_stretches(sensed: SensedMap, radius_m: float, a: np.ndarray,
                    b: np.ndarray) -> np.ndarray:
    """
    Return which stretches ``a[i] -> b[i]`` (K, 2) of driven paths the map shows nothing on.

    A stretch is blocked where an occupied cell's centre lies nearer to it than the robot's
    radius less one cell: the return in that cell lies within half a cell diagonal of the centre,
    so it would have been touched. Only occupied cells count, not the grid's edge: the robot
    drove there.
    """
    if not len(a) or not sensed.occupied.any():
        return np.ones(len(a), dtype=bool)
    t = np.linspace(0.0, 1.0, STRETCH_SAMPLES)[None, :, None]
    samples = (a[:, None, :] * (1.0 - t) + b[:, None, :] * t).reshape(-1, 2)
    distance = sensed.occupied_distance_at(samples).reshape(len(a), STRETCH_SAMPLES)
    return np.all(distance >= radius_m - sensed.grid.resolution, axis=1)


def known_way(sensed: SensedMap, clearance: Clearance, start_xy, goal_xy, proven,
              driven=()) -> np.ndarray | None:
    """
    Return the shortest known way (M, 2) from ``start_xy`` to the goal, None if there is none.

    ``proven`` are driven paths that reached the goal, ``driven`` the path of this attempt so
    far (it ends where the robot stands). The way follows those paths and straight chords the
    sensed free space allows at the hard margin (module docstring); it is string-pulled and its
    corners are cut where the map allows. Stretches of a driven path are kept even where the
    map would not allow them at the hard margin: they were driven.
    """
    start = np.asarray(start_xy, dtype=float).reshape(2)
    goal = np.asarray(goal_xy, dtype=float).reshape(2)
    proven = [np.asarray(p, dtype=float).reshape(-1, 2) for p in proven]
    driven = np.asarray(driven, dtype=float).reshape(-1, 2)
    points, owner = _chains(proven + [driven])
    source, target = len(points), len(points) + 1
    nodes = np.vstack([points, start, goal])
    rows, cols, weights = [], [], []

    def join(a, b):
        rows.extend(np.asarray(a).tolist())
        cols.extend(np.asarray(b).tolist())
        weights.extend(np.linalg.norm(nodes[a] - nodes[b], axis=1).tolist())

    along = np.flatnonzero(owner[:-1] == owner[1:]) if len(owner) else np.zeros(0, int)
    along = along[clear_stretches(sensed, clearance.radius_m, points[along], points[along + 1])]
    join(along, along + 1)  # every stretch of a known path the map shows nothing on
    ends = [np.flatnonzero(owner == k)[-1] for k in range(len(proven))
            if np.any(owner == k)]
    near_goal = [e for e in ends if np.linalg.norm(points[e] - goal) <= GOAL_JOIN_M]
    join(np.array(near_goal, dtype=int), np.full(len(near_goal), target))
    if len(driven):
        here = np.flatnonzero(owner == len(proven))[-1]
        join(np.array([source]), np.array([here]))

    model = route_model(sensed, clearance, Mode.CONSERVATIVE, start, goal)
    tree = cKDTree(points) if len(points) else None
    pairs = (np.array(sorted(tree.query_pairs(CHORD_M)), dtype=int).reshape(-1, 2)
             if tree is not None else np.zeros((0, 2), dtype=int))
    if len(pairs):
        far_apart = (owner[pairs[:, 0]] != owner[pairs[:, 1]]) | (
            np.abs(pairs[:, 0] - pairs[:, 1]) > 1)
        pairs = pairs[far_apart]
    for end, index in ((source, start), (target, goal)):
        if tree is not None:
            near = np.array(tree.query_ball_point(index, REACH_M), dtype=int)
            pairs = np.vstack([pairs, np.column_stack([near, np.full(len(near), end)])])
    pairs = np.vstack([pairs, [[source, target]]])
    _, feasible = model.segment_cost(nodes[pairs[:, 0]], nodes[pairs[:, 1]])
    feasible |= np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1) <= TOUCH_M
    join(pairs[feasible, 0], pairs[feasible, 1])

    graph = coo_matrix((np.array(weights) + 1e-9, (rows, cols)),
                       shape=(len(nodes), len(nodes))).tocsr()
    distance, predecessor = dijkstra(graph, directed=False, indices=source,
                                     return_predecessors=True)
    if not np.isfinite(distance[target]):
        return None
    order = [target]
    while order[-1] != source:
        order.append(int(predecessor[order[-1]]))
    return pulled(nodes[order[::-1]], model)
