"""
One planning step per scan: local problem -> projected point q_p -> local field -> segment.

:func:`plan_step` plans one scan; the planner's navigator calls :func:`plan_on_problem` on the
local problems it builds itself. The local boundary value problem is the paper's eq. 3: V = 1
at the robot's cell, V = 0 at q_p's cell, homogeneous Neumann on the sensed obstacles and on
the frontier (every cell outside the free C-space is a wall to the field core).

:func:`simulate_first_attempt` runs the paper's first attempt offline, without physics or
ROS: analytic scans of the world's walls (:func:`ehpf_ros.sim.physics.cast_rays`), the robot moved
exactly along each segment to q_p, a new scan there, until the goal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field as dataclass_field
from enum import Enum

import numpy as np

from ehpf_ros.field import harmonic as field
from ehpf_ros.planning.local_problem import (build_local_problem, FULL_CIRCLE_RAD, LocalProblem,
                                             WALL_MARGIN_M)
from ehpf_ros.planning.projection import (choose_projected_point, GAConfig, KnownGeometry,
                                          ProjectedPoint, ProjectionMethod)
from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import path_length, Sensor, World

RESOLUTION_M = 0.05  # [m/cell] of the local grids
HIT_MEMORY_RESOLUTION_M = 0.025  # [m] returns of an attempt closer than this are kept once
MAX_SCANS = 80  # scans before an offline attempt gives up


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
    chord is shorter and just as safe). ``shadow_frontiers`` adds frontier arcs facing shadows
    inside the range (:func:`ehpf_ros.planning.local_problem.shadow_arcs`) to the paper's rim arcs.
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
    """The result of one planning step; ``segment`` is (N, 2) [m], empty without a segment."""

    status: PlanStatus
    problem: LocalProblem
    projected: ProjectedPoint | None
    field: field.HarmonicField | None
    segment: np.ndarray
    times: StageTimes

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


def solve_segment(problem: LocalProblem, target_xy, config: PlannerConfig):
    """Return (field, segment, field_ms, descent_ms): eq. 3 solved, then descended."""
    robot = problem.robot_xy
    target = np.asarray(target_xy, dtype=float)
    grid = problem.grid.with_free(problem.reachable)
    target_cell = tuple(int(v) for v in grid.cell_of(target))
    if target_cell == problem.robot_cell:  # already in q_p's cell: no field to solve
        return None, np.array([robot, target]), 0.0, 0.0
    sources = np.zeros(grid.shape, dtype=bool)
    sinks = np.zeros(grid.shape, dtype=bool)
    sources[problem.robot_cell] = True
    sinks[target_cell] = True
    started = time.perf_counter()
    harmonic = field.solve_field(grid, sources, sinks, field.ObstacleCondition.NEUMANN)
    field_ms = (time.perf_counter() - started) * 1e3
    started = time.perf_counter()
    if config.straighten and problem.line_is_reachable(robot, target):
        # Straightening would replace any descent by this chord: skip the descent.
        return harmonic, np.array([robot, target]), field_ms, \
            (time.perf_counter() - started) * 1e3
    descent = np.asarray(field.descend(harmonic, robot), dtype=float).reshape(-1, 2)
    if len(descent) == 0 or tuple(grid.cell_of(descent[-1])) != target_cell:
        segment = np.zeros((0, 2))
    else:
        # Start exactly at the robot and end exactly at q_p, inside the sink cell.
        inner = descent[1:-1] if np.allclose(descent[0], robot) else descent[:-1]
        segment = np.vstack([robot, inner.reshape(-1, 2), target])
        if config.straighten:
            segment = straighten(segment, problem)
    return harmonic, segment, field_ms, (time.perf_counter() - started) * 1e3


def plan_step(pose, angles_body: np.ndarray, ranges: np.ndarray, sensor: Sensor,
              robot_radius_m: float, goal_xy, visited_xy=(),
              config: PlannerConfig = PlannerConfig(), excluded_arcs=(),
              range_min_m: float = 0.0, known_hits=None, bounds=None) -> LocalPlan:
    """
    Plan the next segment from one scan taken at ``pose`` (x, y, yaw).

    Raises :class:`ehpf_ros.planning.local_problem.ScanError` for a malformed scan (no beams,
    lengths that disagree, no valid beam) or a non-finite pose. ``visited_xy`` are the points
    already visited this attempt; ``excluded_arcs`` are frontier arcs of this scan not to be
    chosen; ``known_hits`` are the returns of the earlier scans of this attempt
    (:func:`remember_hits`), for the look at the known geometry in
    :func:`ehpf_ros.planning.projection.choose_projected_point`, and ``bounds`` (xmin, ymin, xmax,
    ymax) [m] the outer walls it may assume.
    """
    started = time.perf_counter()
    problem = build_local_problem(pose, angles_body, ranges, sensor.range_m, sensor.fov_rad,
                                  robot_radius_m, config.resolution_m, config.wall_margin_m,
                                  range_min_m, config.shadow_frontiers,
                                  config.shadow_clearance_m)
    problem_ms = (time.perf_counter() - started) * 1e3
    return plan_on_problem(problem, goal_xy, visited_xy, config, excluded_arcs, known_hits,
                           bounds, problem_ms)


def plan_on_problem(problem: LocalProblem, goal_xy, visited_xy=(),
                    config: PlannerConfig = PlannerConfig(), excluded_arcs=(), known_hits=None,
                    bounds=None, problem_ms: float = 0.0) -> LocalPlan:
    """
    Plan a segment on a local problem already built: q_p, then the local field and its descent.

    The second half of :func:`plan_step` (the arguments mean the same), for a caller that
    builds the local problem itself and only on the scans that need one (the navigator's
    :class:`ehpf_ros.planning.navigator.ScanView`); ``problem_ms`` is what building it cost.
    """
    started = time.perf_counter()
    visited = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
    projected = choose_projected_point(problem, goal_xy, visited, config.ga, excluded_arcs,
                                       known_hits, bounds)
    projection_ms = (time.perf_counter() - started) * 1e3
    if projected is None:
        return LocalPlan(PlanStatus.NO_FRONTIER, problem, None, None, np.zeros((0, 2)),
                         StageTimes(problem_ms, projection_ms))
    harmonic, segment, field_ms, descent_ms = solve_segment(problem, projected.xy, config)
    status = PlanStatus.SEGMENT if len(segment) >= 2 else PlanStatus.NO_PATH
    return LocalPlan(status, problem, projected, harmonic, segment,
                     StageTimes(problem_ms, projection_ms, field_ms, descent_ms))


def remember_hits(known_hits, new_hits, resolution_m: float = HIT_MEMORY_RESOLUTION_M):
    """
    Return the returns seen so far (H, 2) [m] with the new ones added, one per small cell.

    Scans overlap, so most returns fall where earlier ones did; keeping one point per
    ``resolution_m`` cell keeps the memory of an attempt to the size of the walls it has seen.
    """
    points = np.vstack([np.asarray(known_hits, dtype=float).reshape(-1, 2),
                        np.asarray(new_hits, dtype=float).reshape(-1, 2)])
    if not len(points):
        return points
    _, first = np.unique(np.floor(points / resolution_m).astype(np.int64), axis=0,
                         return_index=True)
    return points[np.sort(first)]


class HitMemory:
    """
    The returns of an attempt's scans, one per small cell, gathered scan by scan.

    The same points as :func:`remember_hits` applied to every scan in turn (the first return
    in each ``resolution_m`` cell, in the order seen), at a cost that grows with the new
    returns of a scan only, not with all those kept: the planner adds every scan it reads.
    """

    def __init__(self, resolution_m: float = HIT_MEMORY_RESOLUTION_M):
        self.resolution_m = resolution_m
        self._cells: set[int] = set()
        self._chunks: list[np.ndarray] = []
        self._points: np.ndarray | None = np.zeros((0, 2))

    def add(self, hits):
        """Keep the returns (K, 2) [m] that fall in a cell with none kept yet."""
        hits = np.asarray(hits, dtype=float).reshape(-1, 2)
        if not len(hits):
            return
        cells = np.floor(hits / self.resolution_m).astype(np.int64)
        keys = (cells[:, 0] << 32) + cells[:, 1]  # one integer per cell (|index| < 2**31)
        new = []
        for i, key in enumerate(keys.tolist()):
            if key not in self._cells:
                self._cells.add(key)
                new.append(i)
        if new:
            self._chunks.append(hits[new])
            self._points = None

    @property
    def points(self) -> np.ndarray:
        """Return the kept returns (H, 2) [m]."""
        if self._points is None:
            self._points = np.vstack(self._chunks)
        return self._points

    def __len__(self) -> int:
        """Return the number of returns kept."""
        return len(self._cells)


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


@dataclass(frozen=True)
class FirstAttempt:
    """An offline first attempt: driven path, every q_p, and how many local fields it took."""

    reached: bool
    path: np.ndarray  # (N, 2) [m]
    projected: tuple[ProjectedPoint, ...]
    fields: int  # local fields solved in all
    fields_before_goal_in_view: int  # local fields solved before a scan saw the goal
    plans: tuple[LocalPlan, ...]

    @property
    def length_m(self) -> float:
        """Return the driven path length [m]."""
        return path_length(self.path)


def scan_at(world: World, walls: WallGeometry, pose) -> tuple[np.ndarray, np.ndarray]:
    """Return the body beam angles and the analytic ranges of the world's sensor at ``pose``."""
    angles = beam_angles(world.sensor)
    ranges = cast_rays(np.asarray(pose[:2], float), angles + pose[2], walls, world.sensor.range_m)
    return angles, ranges


def simulate_first_attempt(world: World, config: PlannerConfig = PlannerConfig(),
                           max_scans: int = MAX_SCANS, start=None,
                           known_geometry: bool = True) -> FirstAttempt:
    """
    Drive the first attempt offline: scan, plan, move exactly along the segment, repeat.

    The heading after a segment is the direction of its last stretch, so a 180 degree sensor
    looks where the robot went. When a scan leaves no free arc, the robot turns by its field of
    view and scans again (once per turn up to a full turn) before it gives up. ``start`` (x, y,
    yaw) replaces the world's start pose. With ``known_geometry`` every plan sees the returns of
    the scans before it (:func:`remember_hits`) and the world's bounds (its outer walls);
    without, each plan knows only its own scan.
    """
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    pose = tuple(float(v) for v in (world.start if start is None else start))
    path = [np.array(pose[:2])]
    known_hits = np.zeros((0, 2))
    visited = [np.array(pose[:2])]
    plans = []
    turns = 0
    fields_before = None
    reached = False
    for _ in range(max_scans):
        angles, ranges = scan_at(world, walls, pose)
        plan = plan_step(pose, angles, ranges, world.sensor, world.robot_radius_m, world.goal,
                         visited, config, known_hits=known_hits if known_geometry else None,
                         bounds=world.bounds if known_geometry else None)
        plans.append(plan)
        known_hits = remember_hits(known_hits, plan.problem.hits)
        if plan.status is not PlanStatus.SEGMENT:
            turns += 1
            if turns * world.sensor.fov_rad > 2.0 * math.pi + 1e-9:
                break
            pose = (pose[0], pose[1], pose[2] + world.sensor.fov_rad)
            continue
        turns = 0
        if plan.goal_in_view and fields_before is None:
            fields_before = sum(p.field is not None for p in plans) - 1
        segment = plan.segment
        path.extend(segment[1:])
        heading = segment[-1] - segment[-2]
        yaw = math.atan2(heading[1], heading[0])
        if known_geometry and world.sensor.fov_rad < FULL_CIRCLE_RAD:
            yaw = way_on_yaw(known_hits, world.goal, segment, world.robot_radius_m,
                             world.bounds)
        pose = (float(segment[-1, 0]), float(segment[-1, 1]), yaw)
        visited.append(segment[-1])
        if plan.goal_in_view:
            reached = True
            break
    fields = sum(p.field is not None for p in plans)
    return FirstAttempt(reached=reached, path=np.array(path),
                        projected=tuple(p.projected for p in plans if p.projected is not None),
                        fields=fields,
                        fields_before_goal_in_view=fields if fields_before is None
                        else fields_before,
                        plans=tuple(plans))
