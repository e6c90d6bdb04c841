"""
What the scans have shown, as a way round it: the returns so far and the cost to the goal.

:class:`KnownGeometry` turns the returns of the scans so far (and the outer walls) into a
coarse grid of blocked cells and the length of the way round them to the goal from any point
(unknown space counted free; walls seen going on out of sight continued,
:func:`wall_continuations`), with scipy's Dijkstra on 16-connected moves
(:func:`ehpf_ros.world.grid.grid_moves`: within 2.7 % of the straight length in any direction,
where 8-connected moves are up to 8 % long and bias the choice by direction). The projected point's
choice (:mod:`ehpf_ros.planning.projection`) prices its candidates with it.
"""

from __future__ import annotations

from functools import cached_property
import math

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ehpf_ros.planning.local_problem import FrontierKind, LocalProblem, near_points
from ehpf_ros.world.grid import Grid, grid_moves, SIXTEEN_CONNECTED

KNOWN_RESOLUTION_M = 0.2  # [m/cell] of the grid behind the cost to go round known obstacles
# Known cells are blocked within max(radius - half a cell, this many cells) of a return: a gap
# the disk fits through stays open, and a wall never lets a path slip between its cells.
BLOCK_MIN_CELLS = 0.75
KNOWN_MARGIN_M = 1.0  # [m] that grid reaches this far beyond the robot, the goal and the hits
WAY_ON_M = 1.0  # [m] along the way on to the goal that a robot looks towards (KnownGeometry)
# [m] how far on a wall seen running out of the range is taken to go, and how many times its
# length crossing it there costs. Measured on the backslide suite's families (120 worlds, see
# the README's planner section): none of 0.5 and 1.5 m, 3 and 10 times, did better.
WALL_RUN_M = 1.0
LIKELY_WALL_FACTOR = 5.0
WALL_RUN_SPACING_M = 0.025  # [m] between the points that stand for that continuation
OPEN_END_PROBE_M = 0.1  # [m] a wall gone on this far past its last return would have been seen
WALL_DIRECTION_M = 0.3  # [m] the returns this close to a wall's last one give its direction
# [m] neighbouring returns this far apart in range are two surfaces, the farther going behind
# the nearer: more than a robot fits between, so that a wall seen at a slant is one surface
OCCLUSION_JUMP_M = 0.5
# [m] a wall going behind another is taken to go on where its returns near the end are this long
# and straight (wall_direction): not a post, nor a corner
OCCLUDED_WALL_M = 0.2
OCCLUSION_BEAMS = 1.5  # of the typical beam spacing: neighbouring beams, not a field-of-view gap
SEALED_COST_M = 1e6  # [m] the cost to go of a candidate that known obstacles seal off
IMPASSABLE_M = 1e9  # [m] the length given to a move through a blocked cell: never taken
NEIGHBOURHOOD = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)])


class KnownGeometry:
    """
    The obstacles seen so far, and the length of the way round them to the goal.

    Every return of every scan so far is an obstacle point. A cell of a coarse grid
    (:data:`KNOWN_RESOLUTION_M`, coarse so that the search costs about a millisecond) is blocked
    when its centre lies within about the robot radius of one (:data:`BLOCK_MIN_CELLS`), so
    that a gap the disk fits through stays open; with ``bounds`` (xmin, ymin, xmax, ymax) [m],
    the outer walls that the planner knows of, nothing outside them is a way on (the cost to
    go of a point outside, or of one sealed off, is inf). Unknown space counts as free
    (nothing is known about it), so :meth:`cost_to_goal` is the length of the shortest way on
    that the robot can still hope for: the straight distance (eq. 5's second term) where the
    straight line to the goal is clear of the known obstacles, else a 16-connected grid path
    round them, crossing the cells near ``likely_hits`` (:func:`wall_continuations`) at
    :data:`LIKELY_WALL_FACTOR` times their length. This is what lets the GA choose between the
    two ends of a wall by what it has seen of the wall, and stay with its choice: each step
    along the wall shows more of it, which makes the way back round the other end longer. The
    grid search runs once, on the first :meth:`goal_distance` or :meth:`cost_to_goal` that
    needs it.
    """

    def __init__(self, hits, goal_xy, around_xy, radius_m: float,
                 resolution: float | None = None, likely_hits=(), bounds=None):
        self.hits = np.asarray(hits, dtype=float).reshape(-1, 2)
        self.goal = np.asarray(goal_xy, dtype=float)
        self.bounded = bounds is not None
        resolution = KNOWN_RESOLUTION_M if resolution is None else resolution
        likely_hits = np.asarray(likely_hits, dtype=float).reshape(-1, 2)
        grid = known_grid(self.hits, self.goal, around_xy, likely_hits, bounds, resolution)
        radius_m = max(radius_m - resolution / 2.0, BLOCK_MIN_CELLS * resolution)
        blocked = near_points(grid, self.hits, radius_m, among=np.ones(grid.shape, dtype=bool))
        if bounds is not None:
            x = grid.origin[0] + (np.arange(grid.shape[1]) + 0.5) * resolution
            y = grid.origin[1] + (np.arange(grid.shape[0]) + 0.5) * resolution
            blocked[:, (x < bounds[0] + radius_m) | (x > bounds[2] - radius_m)] = True
            blocked[(y < bounds[1] + radius_m) | (y > bounds[3] - radius_m), :] = True
        self.goal_cell = tuple(int(v) for v in grid.cell_of(self.goal))
        self.goal_inside = bool(grid.contains(np.array(self.goal_cell)))
        if self.goal_inside:
            blocked[self.goal_cell] = False
        self.grid = grid.with_free(~blocked)
        # Cells near points where a wall probably is (wall_continuations) cost
        # LIKELY_WALL_FACTOR times their length to cross: not sealed, as a door may be there.
        self.likely = near_points(grid, likely_hits, radius_m, among=~blocked)
        if self.goal_inside:
            self.likely[self.goal_cell] = False
        self._distance = None

    def clear_to_goal(self, points) -> np.ndarray:
        """Return whether the straight line from each point (P, 2) to the goal is clear."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(points):
            return np.zeros(0, dtype=bool)
        longest = float(np.linalg.norm(self.goal - points, axis=1).max())
        t = np.linspace(0.0, 1.0, max(2, int(np.ceil(2.0 * longest / self.grid.resolution)) + 1))
        samples = points[:, None, :] + t[None, :, None] * (self.goal - points)[:, None, :]
        cells = self.grid.cell_of(samples) + 1  # into the ring round the grid
        clear = self._clear_ringed
        rows = np.clip(cells[..., 0], 0, clear.shape[0] - 1)
        cols = np.clip(cells[..., 1], 0, clear.shape[1] - 1)
        return clear[rows, cols].all(axis=1)

    @cached_property
    def _clear_ringed(self) -> np.ndarray:
        """Return the clear cells (free, no likely wall), in a ring of what lies off the grid."""
        # Off the grid lies nothing known, or, with bounds, the outside of the outer walls.
        return np.pad(self.grid.free & ~self.likely, 1, constant_values=not self.bounded)

    def goal_distance(self) -> np.ndarray:
        """
        Return the grid path length [m] from every cell to the goal's cell (inf: sealed off).

        Blocked cells get their free neighbours' length plus a diagonal, twice over, so that a
        point just inside the coarse inflation (a frontier position near a wall) still has one.
        """
        if self._distance is not None:
            return self._distance
        if not self.goal_inside:  # a goal outside the outer walls: nothing leads there
            self._distance = self._free_distance = np.full(self.grid.shape, np.inf)
            return self._distance
        free = self.grid.free.ravel()
        moves = grid_moves(*self.grid.shape, SIXTEEN_CONNECTED)
        passable = (free[moves.heads] & free[moves.tails]
                    & free[moves.crossed[:, 0]] & free[moves.crossed[:, 1]])
        likely = self.likely.ravel()
        crosses_likely = (likely[moves.heads] | likely[moves.tails]
                          | likely[moves.crossed[:, 0]] | likely[moves.crossed[:, 1]])
        lengths = moves.lengths * self.grid.resolution * np.where(
            crosses_likely, LIKELY_WALL_FACTOR, 1.0)
        lengths[~passable] = IMPASSABLE_M
        graph = csr_matrix((lengths[moves.order], moves.indices, moves.indptr),
                           shape=(free.size, free.size))
        distance = dijkstra(graph, directed=True,
                            indices=int(np.ravel_multi_index(self.goal_cell, self.grid.shape)))
        distance = distance.reshape(self.grid.shape)
        free = self.grid.free
        distance[(distance >= IMPASSABLE_M) | ~free] = np.inf
        step = math.sqrt(2.0) * self.grid.resolution
        for _ in range(2):
            nearby = ndimage.minimum_filter(distance, size=3, mode='constant', cval=np.inf)
            distance = np.where(free, distance, np.minimum(distance, nearby + step))
        self._distance = distance
        self._free_distance = np.where(self.grid.free, distance, np.inf)
        return distance

    def way_on(self, point, distance_m: float = WAY_ON_M) -> float:
        """
        Return the bearing [rad] from ``point`` of the way on to the goal, ``distance_m`` along.

        The straight bearing where the line to the goal is clear, else the direction to the end
        of :meth:`descent`: where a robot with a narrow sensor should look next.
        """
        point = np.asarray(point, dtype=float)
        target = self.goal
        if not self.clear_to_goal(point[None, :])[0]:
            target = self.descent(point, distance_m)[-1]
        return math.atan2(target[1] - point[1], target[0] - point[0])

    def descent(self, point, distance_m: float) -> np.ndarray:
        """Return the cell centres (K, 2) [m] of the steepest descent of the grid path length."""
        distance = self.goal_distance()
        cell = self.grid.cell_of(np.asarray(point, dtype=float))
        steps = np.array([(dr, dc) for dr, dc in SIXTEEN_CONNECTED]
                         + [(-dr, -dc) for dr, dc in SIXTEEN_CONNECTED])
        path = [cell]
        travelled = 0.0
        while travelled < distance_m and self.grid.contains(cell):
            around = cell + steps
            inside = self.grid.contains(around)
            around = around[inside]
            best = around[np.argmin(distance[around[:, 0], around[:, 1]])]
            if not distance[tuple(best)] < distance[tuple(cell)]:
                break
            travelled += float(np.hypot(*(best - cell))) * self.grid.resolution
            cell = best
            path.append(cell)
        return self.grid.centre_of(np.array(path))

    def cost_to_goal(self, points) -> np.ndarray:
        """Return the length [m] of the shortest hoped-for way from each point to the goal."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        cost = np.linalg.norm(self.goal - points, axis=1)
        around = ~self.clear_to_goal(points)
        if around.any():
            cost[around] = np.maximum(cost[around], self.distance_at(points[around]))
        return cost

    def distance_at(self, points) -> np.ndarray:
        """
        Return the grid path length [m] to the goal from each point (P, 2), inf off the grid.

        The least over the free cells of the 3 x 3 around the point's own of the cell's length
        plus the straight step from the point to its centre: continuous across cells, so that
        points in one coarse cell still differ by where they lie.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        distance = self.goal_distance()
        # Only free cells continue to a point: a blocked cell's filled length may come from
        # the far side of a wall.
        free_distance = self._free_distance
        own = self.grid.cell_of(points)
        around = own[:, None, :] + NEIGHBOURHOOD[None, :, :]
        inside = self.grid.contains(around)
        rows = np.where(inside, around[..., 0], 0)
        cols = np.where(inside, around[..., 1], 0)
        step = np.linalg.norm(self.grid.centre_of(around) - points[:, None, :], axis=-1)
        result = np.where(inside, free_distance[rows, cols] + step, np.inf).min(axis=1)
        # A point inside the coarse inflation (no free cell round it) takes its cell's fill.
        own_inside = self.grid.contains(own)
        stuck = ~np.isfinite(result) & own_inside
        result[stuck] = distance[own[stuck, 0], own[stuck, 1]]
        return result


def known_grid(hits, goal_xy, around_xy, likely_hits=(), bounds=None,
               resolution: float = KNOWN_RESOLUTION_M) -> Grid:
    """
    Return the grid a :class:`KnownGeometry` of these inputs covers (all free).

    The points (``around_xy``, the goal, the hits and the likely hits) and
    :data:`KNOWN_MARGIN_M` round them, within ``bounds`` (xmin, ymin, xmax, ymax) where given:
    the places a geometry is built for enter it only through this grid.
    """
    around = np.vstack([np.asarray(around_xy, dtype=float).reshape(-1, 2),
                        np.asarray(goal_xy, dtype=float).reshape(1, 2),
                        np.asarray(hits, dtype=float).reshape(-1, 2),
                        np.asarray(likely_hits, dtype=float).reshape(-1, 2)])
    lo = around.min(axis=0) - KNOWN_MARGIN_M
    hi = around.max(axis=0) + KNOWN_MARGIN_M
    if bounds is not None:  # the outer walls: no way on runs outside them
        lo = np.maximum(lo, np.asarray(bounds[:2], dtype=float))
        hi = np.minimum(hi, np.asarray(bounds[2:], dtype=float))
    return Grid.covering((lo[0], lo[1], hi[0], hi[1]), resolution)


class KnownGeometryCache:
    """
    The last few :class:`KnownGeometry` built, handed out again for the very same geometry.

    The looks of one scan at the known way on (the plans at two wall margins, whether q_p left
    the known way, the way on from the new q_p) see the same returns from a few places. The
    places enter a geometry only through the grid it covers (:func:`known_grid`), mostly the
    whole of the outer walls: where the returns, the goal, the radius, the likely hits, the
    bounds and that grid are equal (compared exactly, never assumed), they share one grid and
    one search.
    """

    SIZE = 3  # geometries kept: the scan's with and without the likely hits, and one more

    def __init__(self):
        self._kept: list[tuple[tuple, KnownGeometry]] = []  # (inputs, geometry), newest first

    def get(self, hits, goal_xy, around_xy, radius_m: float, likely_hits=(),
            bounds=None) -> KnownGeometry:
        """Return ``KnownGeometry(hits, goal_xy, around_xy, radius_m, ...)``, built if new."""
        hits = np.array(hits, dtype=float).reshape(-1, 2)
        goal = np.array(goal_xy, dtype=float)
        likely = np.array(likely_hits, dtype=float).reshape(-1, 2)
        grid = known_grid(hits, goal, around_xy, likely, bounds)
        inputs = (hits, goal, np.array(radius_m, dtype=float), likely,
                  None if bounds is None else np.array(bounds, dtype=float),
                  np.array([*grid.origin, *grid.shape], dtype=float))
        for position, (kept, known) in enumerate(self._kept):
            if all((a is None and b is None) or (a is not None and b is not None
                                                 and np.array_equal(a, b))
                   for a, b in zip(inputs, kept)):
                self._kept.insert(0, self._kept.pop(position))
                return known
        known = KnownGeometry(hits, goal, around_xy, float(radius_m), likely_hits=likely,
                              bounds=bounds)
        self._kept = [(inputs, known), *self._kept[:self.SIZE - 1]]
        return known


def wall_continuations(problem: LocalProblem, length_m: float = WALL_RUN_M) -> np.ndarray:
    """
    Return points (K, 2) [m] that continue the walls this scan saw end out of its sight.

    Where the returns of a wall stop, the wall ends there only if the beams saw past that end.
    It may go on unseen in two ways:

    * out of the range: a rim arc's obstacle end (the beams beside it see nothing) whose wall,
      gone straight on by :data:`OPEN_END_PROBE_M` in the direction of its returns near that
      end (:data:`WALL_DIRECTION_M`), would lie beyond the range;
    * behind a nearer obstacle (:func:`occluded_ends`): the beam beside the wall's last return
      stops on something nearer, and the wall gone on lies in the shadow that casts (cells no
      beam swept, nor an earlier scan, as the problem's ``sensed``).

    Taken as ending right there (unknown counted free), a long wall seen across the view would
    look shortest to pass on its unseen side, while an end the beams saw past is known to be an
    end. So such a wall is continued straight on, ``length_m`` beyond its last return, as far as
    it stays unseen; :class:`KnownGeometry` prices crossing the continuation rather than
    sealing it.
    """
    rim = [arc.obstacle_ends for arc in problem.arcs if arc.kind is FrontierKind.RIM]
    if not len(problem.hits):
        return np.zeros((0, 2))
    steps = np.arange(1, int(length_m / WALL_RUN_SPACING_M) + 1) * WALL_RUN_SPACING_M
    points = []
    for end in (np.vstack(rim) if rim else np.zeros((0, 2))):
        direction = wall_direction(problem.hits, end)
        if direction is None:
            continue
        probe = end + OPEN_END_PROBE_M * direction
        if np.linalg.norm(probe - problem.robot_xy) < problem.sensor_range_m:
            continue  # the beams would have seen the wall go on: it ends here
        points.append(end + steps[:, None] * direction)
    for end, nearer in occluded_ends(problem):
        direction = wall_direction(problem.hits[nearer], end, OCCLUDED_WALL_M)
        if direction is None:
            continue
        run = end + steps[:, None] * direction
        # The cell of the last return may be swept in front of the wall: judged from the probe.
        seen = problem.grid.with_free(problem.sensed).is_free(run) & (steps >= OPEN_END_PROBE_M)
        points.append(run[:int(np.argmax(seen)) if seen.any() else len(run)])
    return np.vstack(points) if points else np.zeros((0, 2))


def wall_direction(hits: np.ndarray, end: np.ndarray,
                   straight_m: float | None = None) -> np.ndarray | None:
    """
    Return the unit direction (2,) a wall runs on in past its last return ``end``, or None.

    The principal axis of the ``hits`` within :data:`WALL_DIRECTION_M` of the end, pointing
    away from their mean; None with fewer than three of them. With ``straight_m`` [m], also
    None unless they span that much along the axis and lie within a tenth of it of the axis
    (rms), as a wall's do and a post's or a corner's do not.
    """
    near = hits[np.linalg.norm(hits - end, axis=1) <= WALL_DIRECTION_M]
    if len(near) < 3:
        return None
    centred = near - near.mean(axis=0)
    _, spread, axes = np.linalg.svd(centred, full_matrices=False)
    direction = axes[0]
    if straight_m is not None:
        along = centred @ direction
        if np.ptp(along) < straight_m or spread[1] / math.sqrt(len(near)) > straight_m / 10.0:
            return None
    return -direction if np.dot(direction, end - near.mean(axis=0)) < 0.0 else direction


def occluded_ends(problem: LocalProblem) -> list[tuple[np.ndarray, np.ndarray]]:
    """
    Return the last returns of walls that go behind a nearer obstacle, each with its wall's hits.

    Neighbouring beams (at most :data:`OCCLUSION_BEAMS` typical beam spacings apart) whose
    returns lie more than :data:`OCCLUSION_JUMP_M` apart in range see two surfaces: the nearer
    one's edge, and the farther one going behind it. Each end comes with a mask of the hits not
    nearer to the robot than it by more than half that jump, its own wall's candidates (not the
    occluder's) for :func:`wall_direction`.
    """
    relative = problem.hits - problem.robot_xy
    distance = np.hypot(relative[:, 0], relative[:, 1])
    if len(distance) < 2:
        return []
    bearing = np.arctan2(relative[:, 1], relative[:, 0])
    order = np.argsort(bearing)
    apart = np.mod(np.diff(bearing[order], append=bearing[order[0]]), 2.0 * np.pi)
    spacing = float(np.median(apart))
    following = np.roll(order, -1)
    jump = distance[following] - distance[order]
    beside = (apart <= OCCLUSION_BEAMS * spacing) & (np.abs(jump) > OCCLUSION_JUMP_M)
    far = np.where(jump > 0.0, following, order)[beside]
    return [(problem.hits[i], distance >= distance[i] - OCCLUSION_JUMP_M / 2.0) for i in far]
