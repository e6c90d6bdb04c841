"""
One planning step on a scan's local problem: projected point q_p -> local field -> segment.

:func:`plan_on_problem` plans on a local problem the navigator has built
(:class:`ehpf_ros.planning.scan_view.ScanView`). The local boundary value problem is the paper's
eq. 3: V = 1 at the robot's cell, V = 0 at q_p's cell, homogeneous Neumann on the sensed
obstacles and on the frontier (every cell outside the free C-space is a wall to the field core).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field as dataclass_field
from functools import cached_property
from enum import Enum

import numpy as np
from scipy.spatial import cKDTree

from ehpf_ros.field import harmonic as field
from ehpf_ros.field.descent import descend
from ehpf_ros.learning.clearance import WALL_MARGIN_M
from ehpf_ros.learning.routes import resample, smooth_corners
from ehpf_ros.planning.known_geometry import KnownGeometry, KnownGeometryCache
from ehpf_ros.planning.local_problem import LocalProblem
from ehpf_ros.planning.projection import (choose_projected_point, GAConfig, ProjectedPoint,
                                          ProjectionMethod)

RESOLUTION_M = 0.05  # [m/cell] of the local grids
# A straightened streamline still runs through the streamline's own points, which bulge out
# round an obstacle (a field's streamlines are not shortest paths); its corners are then cut,
# up to this far from each corner and this many times over, wherever the cut stays reachable
# (smooth_corners), and straightened again: the segment pulls taut round what it passes.
# Measured on the backslide suite (attempt 1, mean ratio to the shortest path): see the README.
TAUT_CUT_M = 0.5  # [m]
TAUT_PASSES = 6
CENTRING_ROUNDS = 12  # of centred_in_gaps' moves: a point's shortfall halves, or its move


class PlanStatus(Enum):
    """The outcome of one planning step."""

    SEGMENT = 'segment'  # a segment towards q_p (or the goal)
    NO_FRONTIER = 'no_frontier'  # no free arc left and the goal not in view: stuck or unreachable
    NO_PATH = 'no_path'  # q_p chosen but the field gave no segment to it


@dataclass(frozen=True)
class PlannerConfig:
    """
    Parameters of a planning step.

    ``straighten`` replaces stretches of the descended streamline by straight lines wherever
    those stay in the reachable free C-space (streamlines from a point source curve; the straight
    chord is shorter and just as safe), then pulls the result taut (:func:`pull_taut`).
    ``shadow_frontiers`` adds frontier arcs facing shadows inside the range
    (:func:`ehpf_ros.planning.local_problem.shadow_arcs`) to the paper's rim arcs.
    """

    resolution_m: float = RESOLUTION_M
    wall_margin_m: float = WALL_MARGIN_M
    ga: GAConfig = dataclass_field(default_factory=GAConfig)
    straighten: bool = True
    shadow_frontiers: bool = True
    shadow_clearance_m: float | None = None  # None: local_problem's default


@dataclass(frozen=True)
class StageTimes:
    """Wall-clock time [ms] of each stage of one planning step."""

    local_problem_ms: float = 0.0
    projection_ms: float = 0.0  # goal test, line of sight and the GAs
    field_ms: float = 0.0
    descent_ms: float = 0.0  # descent and straightening

    @property
    def total_ms(self) -> float:
        """Return the sum of the stages [ms]."""
        return self.local_problem_ms + self.projection_ms + self.field_ms + self.descent_ms


@dataclass(frozen=True)
class LocalPlan:
    """
    The result of one planning step; ``segment`` is (N, 2) [m], empty without a segment.

    ``has_field`` says whether the step has a local field (none without a q_p, nor in q_p's
    own cell). Where the segment is the straight chord to q_p the field decides nothing the
    robot does: it is solved on the first read of :attr:`field` (the node draws it after the
    command has gone out), not before the segment is known. ``solved`` is a field solved at
    once, for the descent.
    """

    status: PlanStatus
    problem: LocalProblem
    projected: ProjectedPoint | None
    solved: field.HarmonicField | None
    segment: np.ndarray
    times: StageTimes

    @property
    def has_field(self) -> bool:
        """Whether the step has a local field: a q_p outside the robot's own cell."""
        return self.projected is not None and not in_robot_cell(self.problem, self.projected.xy)

    @cached_property
    def field(self) -> field.HarmonicField | None:
        """Return the local harmonic potential of eq. 3, solved on the first read if it waited."""
        if self.solved is not None or not self.has_field:
            return self.solved
        return solve_local_field(self.problem, self.projected.xy)

    @property
    def goal_in_view(self) -> bool:
        """Whether this step's segment ends at the goal."""
        return self.projected is not None and self.projected.method is ProjectionMethod.GOAL


def straighten(polyline: np.ndarray, problem: LocalProblem) -> np.ndarray:
    """
    Return the polyline with vertices skipped wherever the straight chord stays reachable.

    Greedy from the start: from each kept vertex, jump to the farthest later vertex that a
    straight reachable line reaches (found by bisection, then checked, so every chord is safe).
    """
    points = np.asarray(polyline, dtype=float)
    if len(points) <= 2:
        return points
    kept = [0]
    while kept[-1] < len(points) - 1:
        i = kept[-1]
        lo, hi = i + 1, len(points) - 1  # lo is always reachable: consecutive descent points
        if problem.line_is_reachable(points[i], points[hi]):
            lo = hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if problem.line_is_reachable(points[i], points[mid]):
                lo = mid
            else:
                hi = mid
        kept.append(lo)
    return points[kept]


def pull_taut(polyline: np.ndarray, problem: LocalProblem) -> np.ndarray:
    """
    Return the polyline straightened, its corners cut where the cut stays reachable, straightened.

    :func:`straighten` keeps vertices of the streamline, which bends wide of an obstacle; the
    cuts (:func:`ehpf_ros.learning.routes.smooth_corners`, :data:`TAUT_CUT_M`,
    :data:`TAUT_PASSES`) move the way in towards the obstacle, as far as the free C-space allows.
    The polyline only gets shorter. A cut inherits the rest of the edges it cuts, whose sampled
    cells differ from the whole edge's: where a segment of the result is not reachable on its
    own samples, the straightened polyline is returned instead. (The second straightening
    checks every chord it takes, so such a segment is one of the cut polyline's own edges.)
    """
    straight = straighten(polyline, problem)
    taut = straighten(smooth_corners(straight, problem, TAUT_CUT_M, TAUT_PASSES), problem)
    _, reachable = problem.segment_cost(taut[:-1], taut[1:])
    return taut if reachable.all() else straight


def in_robot_cell(problem: LocalProblem, target_xy) -> bool:
    """Return whether a point lies in the robot's own cell of the problem's grid."""
    cell = problem.grid.cell_of(np.asarray(target_xy, dtype=float))
    return tuple(int(v) for v in cell) == problem.robot_cell


def solve_local_field(problem: LocalProblem, target_xy) -> field.HarmonicField | None:
    """Return eq. 3's field on the reachable cells, from the robot to q_p; None in its cell."""
    if in_robot_cell(problem, target_xy):
        return None
    grid = problem.grid.with_free(problem.reachable)
    sources = np.zeros(grid.shape, dtype=bool)
    sinks = np.zeros(grid.shape, dtype=bool)
    sources[problem.robot_cell] = True
    sinks[tuple(int(v) for v in grid.cell_of(np.asarray(target_xy, dtype=float)))] = True
    return field.solve_field(grid, sources, sinks, field.ObstacleCondition.NEUMANN)


def solve_segment(problem: LocalProblem, target_xy, config: PlannerConfig):
    """
    Return (field, segment, field_ms, descent_ms): eq. 3 solved, then descended.

    The field is None where the segment needs none: in q_p's own cell, and where the straight
    chord to q_p stays reachable, which straightening would put in place of any descent.
    """
    robot = problem.robot_xy
    target = np.asarray(target_xy, dtype=float)
    chord = np.array([robot, target])
    if in_robot_cell(problem, target):  # already in q_p's cell: no field to solve
        return None, chord, 0.0, 0.0
    started = time.perf_counter()
    if config.straighten and problem.line_is_reachable(robot, target):
        return None, chord, 0.0, (time.perf_counter() - started) * 1e3
    started = time.perf_counter()
    harmonic = solve_local_field(problem, target)
    field_ms = (time.perf_counter() - started) * 1e3
    started = time.perf_counter()
    grid = harmonic.grid
    target_cell = tuple(int(v) for v in grid.cell_of(target))
    descent = np.asarray(descend(harmonic, robot), dtype=float).reshape(-1, 2)
    if len(descent) == 0 or tuple(grid.cell_of(descent[-1])) != target_cell:
        segment = np.zeros((0, 2))
    else:
        # Start exactly at the robot and end exactly at q_p, inside the sink cell.
        inner = descent[1:-1] if np.allclose(descent[0], robot) else descent[:-1]
        segment = np.vstack([robot, inner.reshape(-1, 2), target])
        if config.straighten:
            segment = pull_taut(segment, problem)
    return harmonic, segment, field_ms, (time.perf_counter() - started) * 1e3


def centred_in_gaps(segment: np.ndarray, hits: np.ndarray, clearance_m: float,
                    spacing_m: float) -> np.ndarray:
    """
    Return the segment resampled every ``spacing_m`` [m], pushed off returns too near it.

    Each inner point nearer than ``clearance_m`` [m] to a return is moved away from its nearest
    one by half the shortfall, :data:`CENTRING_ROUNDS` times over, where that takes it further
    from every return (else by half as much the next time): in a gap with a band of that
    clearance it settles in the band, in a narrower one between its sides. A path through cells
    only partly clear (:meth:`ehpf_ros.planning.local_problem.NearPoints.covering`) may run
    along their far edge, where the walls are nearer than the clearance; the robot and q_p stay
    where they are.
    """
    points = resample(np.asarray(segment, dtype=float), spacing_m)
    hits = np.asarray(hits, dtype=float).reshape(-1, 2)
    if len(points) < 3 or not len(hits):
        return points
    tree = cKDTree(hits)
    inner = points[1:-1].copy()
    share = np.full(len(inner), 0.5)  # of the shortfall a point is moved by
    distance, nearest = tree.query(inner)
    for _ in range(CENTRING_ROUNDS):
        push = np.flatnonzero((distance < clearance_m) & (distance > 0.0))
        if not len(push):
            break
        away = (inner[push] - hits[nearest[push]]) / distance[push, None]
        moved = inner[push] + (share[push] * (clearance_m - distance[push]))[:, None] * away
        moved_distance, moved_nearest = tree.query(moved)
        # A move towards the other side of a gap narrower than the clearance is taken only
        # while it gains: the point settles between the sides, the move halved each miss.
        better = moved_distance > distance[push]
        taken = push[better]
        inner[taken], distance[taken] = moved[better], moved_distance[better]
        nearest[taken] = moved_nearest[better]
        share[push[~better]] *= 0.5
    return np.vstack([points[:1], inner, points[-1:]])


def plan_on_problem(problem: LocalProblem, goal_xy, visited_xy=(),
                    config: PlannerConfig = PlannerConfig(), excluded_arcs=(), known_hits=None,
                    bounds=None, problem_ms: float = 0.0,
                    known_cache: KnownGeometryCache | None = None) -> LocalPlan:
    """
    Plan a segment on a local problem already built: q_p, then the local field and its descent.

    ``visited_xy`` are the points already visited this attempt; ``excluded_arcs`` are frontier
    arcs of this scan not to be chosen; ``known_hits`` are the returns of the earlier scans
    (:attr:`ehpf_ros.learning.sensed_map.SensedMap.returns`), for the look at the known geometry in
    :func:`ehpf_ros.planning.projection.choose_projected_point`, and ``bounds`` (xmin, ymin,
    xmax, ymax) [m] the outer walls it may assume; ``problem_ms`` is what building the problem
    cost. ``known_cache`` hands that look's geometry on to other plans of the same scan.
    """
    projected, projection_ms = project_on_problem(problem, goal_xy, visited_xy, config,
                                                  excluded_arcs, known_hits, bounds,
                                                  known_cache)
    return plan_to(problem, projected, config, problem_ms, projection_ms)


def project_on_problem(problem: LocalProblem, goal_xy, visited_xy=(),
                       config: PlannerConfig = PlannerConfig(), excluded_arcs=(),
                       known_hits=None, bounds=None,
                       known_cache: KnownGeometryCache | None = None, ahead=None
                       ) -> tuple[ProjectedPoint | None, float]:
    """
    Return the q_p of :func:`plan_on_problem` (None: no free arc) and what it cost [ms].

    ``ahead`` (2,): only frontier positions on its side of the robot are candidates.
    """
    started = time.perf_counter()
    visited = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
    projected = choose_projected_point(problem, goal_xy, visited, config.ga, excluded_arcs,
                                       known_hits, bounds, known_cache, ahead)
    return projected, (time.perf_counter() - started) * 1e3


def plan_to(problem: LocalProblem, projected: ProjectedPoint | None, config: PlannerConfig,
            problem_ms: float = 0.0, projection_ms: float = 0.0) -> LocalPlan:
    """Return the plan to a q_p already chosen: its local field solved and descended."""
    # A scan of degenerate geometry (beams 1e-20 rad apart, say) can leave no finite q_p.
    if projected is None or not np.all(np.isfinite(projected.xy)):
        return LocalPlan(PlanStatus.NO_FRONTIER, problem, None, None, np.zeros((0, 2)),
                         StageTimes(problem_ms, projection_ms))
    harmonic, segment, field_ms, descent_ms = solve_segment(problem, projected.xy, config)
    status = PlanStatus.SEGMENT if len(segment) >= 2 else PlanStatus.NO_PATH
    return LocalPlan(status, problem, projected, harmonic, segment,
                     StageTimes(problem_ms, projection_ms, field_ms, descent_ms))


def way_on_yaw(known_hits, goal_xy, segment: np.ndarray, robot_radius_m: float,
               bounds=None) -> float:
    """
    Return the yaw [rad] a narrow sensor should look in at the end of a segment.

    Along the way on round what is known
    (:meth:`ehpf_ros.planning.projection.KnownGeometry.way_on`), not back the way the last stretch
    happened to come (the door the robot stands in, the wall it passed). ``known_hits`` are the
    returns seen so far, ``bounds`` the outer walls.
    """
    segment = np.asarray(segment, dtype=float).reshape(-1, 2)
    return KnownGeometry(known_hits, goal_xy, segment, robot_radius_m,
                         bounds=bounds).way_on(segment[-1])
