"""
The planner's state machine without ROS: one scan in, one velocity command and the outputs out.

The ``planner`` node (ehpf_ros/nodes/planner.py) only converts messages and publishes; every
decision is taken here, so that tests can drive a :class:`Navigator` with the physics world and
its lidar directly. Feed it each scan with the pose of the same instant
(:meth:`Navigator.step`); it answers with exactly one command (zero when it stops, waits or
refuses the input), the statuses to publish, the local fields it solved and log lines.

What it knows of the world is what a robot would: its own radius, its sensor, the goal, the
outer bounds of the workspace (to refuse goals outside them). Never the walls: those it sees.

Attempt 1, and any attempt without a route (the paper's section 2.2):

- on the first scan, on reaching q_p, when a newly seen return blocks the rest of the segment
  (:meth:`ScanView.blocks`), when the goal comes into view, or after ``progress_timeout_s``
  simulated seconds without progress along it (STUCK: the frontiers near that q_p are
  excluded), it builds the local problem of the scan, chooses q_p and solves the local field
  (eq. 3) for the segment (:func:`ehpf_ros.planning.local_planner.plan_on_problem`); q_p is chosen
  with the returns of every scan of the attempt so far
  (:class:`ehpf_ros.planning.local_planner.HitMemory`) and the outer walls, so that the way round
  what it has already seen counts;
- on reaching q_p a narrow (180 degree) sensor first turns towards the way on round what is
  known (:func:`ehpf_ros.planning.local_planner.way_on_yaw`), as the offline first attempt does;
- between plans it tracks the segment by pure pursuit (:mod:`ehpf_ros.planning.control`);
- it stops at the goal (GOAL_REACHED), and with UNREACHABLE when no frontier is left or when,
  before a plan, the walls sensed so far enclose the goal (:func:`goal_enclosed`), unless an
  earlier attempt reached the goal: then it takes the known way instead.

From attempt 2 on it follows a route (:class:`ehpf_ros.planning.route_following.RouteFollower`):
the optimiser's evolved one if it passes the clearance check on this map and beats the known way
(:func:`ehpf_ros.learning.known_way.known_way`), else the known way; it drives the route itself,
stretch by stretch, and replaces it where a newly seen wall blocks it, where it makes no
progress, or, for a bet on unseen space, once the bet would exceed its budget.

Poses are (x [m], y [m], yaw [rad]) in the odom (= world) frame; times are simulated seconds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field as dataclass_field, replace

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ehpf_ros.learning.clearance import CHECK_MARGIN_M, Clearance, HARD_MARGIN_M, WALL_MARGIN_M
from ehpf_ros.learning.evolution import Mode
from ehpf_ros.learning.known_way import ProvenPaths
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.control import ControllerConfig, lookahead_point, track
from ehpf_ros.planning.local_planner import (HitMemory, LocalPlan, plan_on_problem, PlannerConfig,
                                             PlanStatus, StageTimes, way_on_yaw)
from ehpf_ros.planning.local_problem import (build_local_problem, check_scan, clean_ranges,
                                             hit_points, line_samples, LocalProblem,
                                             MAX_WEDGE_INCREMENTS, Recall, ScanError)
from ehpf_ros.planning.projection import ProjectionMethod
from ehpf_ros.planning.route_following import RouteFollower
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.model import bound_segments, path_length, Sensor, World, wrap_angle

GOAL_TOLERANCE_M = 0.10  # [m] the goal counts as reached this close
WAYPOINT_TOLERANCE_M = 0.20  # [m] q_p (or a via point) counts as reached this close
PROGRESS_TIMEOUT_S = 5.0  # [s] simulated time without progress along a segment -> STUCK
PROGRESS_STEP_M = 0.05  # [m] the remaining segment must shrink by this much to be progress
STUCK_RADIUS_M = 0.4  # [m] arcs with a point this close to a q_p that led nowhere are excluded
MAX_LOCAL_FIELDS = 150  # local fields in one attempt before it is given up as UNREACHABLE
STATUS_PERIOD_S = 1.0  # [s] simulated time between two status reports at the latest
TURN_TOLERANCE_RAD = 0.1  # [rad] a turn to look elsewhere (narrow sensors) is done this close
ALIGN_RAD = math.radians(10.0)  # [rad] a new segment this far off the heading is turned to first
ROUTE_ALIGN_RAD = math.radians(20.0)  # [rad] the same for a segment along a route
MIN_PATH_STEP_M = 1e-3  # [m] a pose this close to the last one is not added to the path
EXPECTED_RETURN_SLACK_M = 0.1  # [m] a known wall this far inside the range must give a return
# A bet on unseen space is given up once the distance driven plus the known way on exceeds
# (1 + this) times the best proven length: the most a bet may cost, as a fraction.
EXPLORE_BUDGET = 0.25
MAX_BETS = 3  # routes through unseen space one attempt takes up at most
# [m] of eq. 6 a plan at the hard margin must save to be taken over one at the wall margin:
# about a robot's width, so that only a way on, not a few centimetres, is worth the clearance.
NARROW_GAIN_M = 0.5
# [m] odometry this far outside the workspace bounds is a fault (the outer walls lie on them)
POSE_BOUNDS_SLACK_M = 1.0
ROUTE_LOOKAHEAD_M = 0.15  # [m] pure pursuit look-ahead along a route (at most the controller's)
ENCLOSURE_NOISE_M = 0.01  # [m] range noise allowed for before sensed walls count as closed
ENCLOSURE_SEED_CELLS = 2.0  # the robot (goal) side is the passable cells this near to it


@dataclass(frozen=True)
class RobotModel:
    """What the planner knows before it sees anything: its body, its sensor, the workspace."""

    radius_m: float
    sensor: Sensor
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax [m]
    wall_thickness_m: float  # [m] of the outer walls, which lie on the bounds
    goal: tuple[float, float]  # the default goal [m]

    @classmethod
    def of(cls, world: World) -> RobotModel:
        """Return the model of a world's robot: radius, sensor, bounds, goal (not the walls)."""
        return cls(world.robot_radius_m, world.sensor, tuple(world.bounds),
                   world.wall_thickness_m, tuple(world.goal))


@dataclass(frozen=True)
class NavigatorConfig:
    """Parameters of the navigator; the node fills them from its ROS parameters."""

    planner: PlannerConfig = dataclass_field(
        default_factory=lambda: PlannerConfig(wall_margin_m=WALL_MARGIN_M))
    controller: ControllerConfig = dataclass_field(default_factory=ControllerConfig)
    attempts: int = 3
    goal_tolerance_m: float = GOAL_TOLERANCE_M
    waypoint_tolerance_m: float = WAYPOINT_TOLERANCE_M
    progress_timeout_s: float = PROGRESS_TIMEOUT_S
    max_local_fields: int = MAX_LOCAL_FIELDS
    # The optimiser's mode: whether a route may cross unseen space (EXPLORE bets on it).
    route_mode: Mode = Mode.EXPLORE
    hard_margin_m: float = HARD_MARGIN_M  # [m] see ehpf_ros.learning.clearance
    check_margin_m: float = CHECK_MARGIN_M  # [m] see ehpf_ros.learning.clearance
    explore_budget: float = EXPLORE_BUDGET  # fraction of the best proven length
    max_bets: int = MAX_BETS
    replan_in_view: bool = True  # replan as soon as the goal (a later via point) is in view
    # A new segment starting more than this off the heading [rad] is turned to on the spot
    # first (None: pure pursuit alone); see Navigator._align_with_segment.
    align_rad: float | None = ALIGN_RAD
    route_align_rad: float | None = ROUTE_ALIGN_RAD  # the same while following a route


@dataclass
class Step:
    """What one scan gives: the command, and what the node is to publish and log."""

    command: tuple[float, float] = (0.0, 0.0)  # forward speed [m/s], turn rate [rad/s]
    statuses: list[PlannerStatus] = dataclass_field(default_factory=list)
    plans: list[LocalPlan] = dataclass_field(default_factory=list)  # local fields solved
    segment: np.ndarray | None = None  # (N, 2) the new current segment, when it changed
    logs: list[tuple[str, str]] = dataclass_field(default_factory=list)  # (level, text)
    attempt_ended: bool = False  # GOAL_REACHED or UNREACHABLE in this step
    accepted: bool = False  # the scan and pose were used (not refused, not out of order)
    times: StageTimes = dataclass_field(default_factory=StageTimes)  # of this step's work [ms]


def arcs_near(problem: LocalProblem, points: np.ndarray, radius_m: float) -> list[int]:
    """Return the indices of the frontier arcs with a position within ``radius_m`` of a point."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        return []
    return [i for i, arc in enumerate(problem.arcs)
            if np.linalg.norm(arc.points[:, None, :] - points[None], axis=-1).min() <= radius_m]


def goal_enclosed(sensed: SensedMap, start_xy, goal_xy, robot_radius_m: float,
                  outer_wall_thickness_m: float = 0.0) -> bool:
    """
    Return whether the sensed walls alone leave the disk robot no way from start to goal.

    True only when no world that agrees with the map lets the robot through: unknown cells
    count as passable, and a cell is closed only when its centre lies nearer than the robot
    radius (without any wall margin) less a cell diagonal and :data:`ENCLOSURE_NOISE_M` to an
    occupied cell or to the outer walls (on the grid's edge, ``outer_wall_thickness_m`` thick,
    known before they are seen). A return lies within half
    a cell diagonal of its cell's centre, and so does every point of a path of the centre of
    the cell it crosses, so a gap the disk fits through is never closed; gaps narrower than the
    robot by more than that slack are. Connectivity is 8-neighbour (again on the open side).
    The robot's (goal's) side is every passable cell within :data:`ENCLOSURE_SEED_CELLS` of
    it; with none on either side there is no verdict (False): the other checks decide.
    """
    resolution = sensed.grid.resolution
    closed_within = robot_radius_m - resolution * math.sqrt(2.0) - ENCLOSURE_NOISE_M
    rows, cols = sensed.grid.shape
    row, col = np.indices(sensed.grid.shape)
    to_edge = resolution * np.minimum(np.minimum(row + 0.5, rows - row - 0.5),
                                      np.minimum(col + 0.5, cols - col - 0.5))
    passable = ((sensed.obstacle_distance() >= closed_within)
                & (to_edge - outer_wall_thickness_m / 2.0 >= closed_within))
    labels, _ = ndimage.label(passable, structure=np.ones((3, 3), dtype=bool))
    sides = []
    reach = int(math.ceil(ENCLOSURE_SEED_CELLS))
    offsets = np.stack(np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1),
                                   indexing='ij'), axis=-1).reshape(-1, 2)
    for point in (start_xy, goal_xy):
        point = np.asarray(point, dtype=float).reshape(2)
        cells = sensed.grid.cell_of(point) + offsets
        cells = cells[sensed.grid.contains(cells)]
        near = np.linalg.norm(sensed.grid.centre_of(cells) - point, axis=1) \
            <= ENCLOSURE_SEED_CELLS * resolution
        cells = cells[near]
        cells = cells[passable[cells[:, 0], cells[:, 1]]]
        if len(cells) == 0:
            return False
        sides.append(set(labels[cells[:, 0], cells[:, 1]].tolist()))
    return not (sides[0] & sides[1])


def expected_return(robot: RobotModel, pose, angles_world: np.ndarray,
                    sensed: SensedMap) -> float:
    """
    Return the distance [m] of the nearest known wall in view within the range, inf if none.

    Known walls are the outer walls on the bounds and the cells that earlier scans found
    occupied. Used to refuse a scan without a single return where one must have come back, so
    an occupied cell counts only well inside the field of view: the return that marked it lies
    anywhere in the cell, and a beam must pass through it, so the cell's angular half-width and
    a beam increment are kept from either edge (a narrow sensor beside a wall it has just
    turned away from would otherwise be refused for ever, standing still).
    """
    bounds = WallGeometry.of(bound_segments(robot.bounds), robot.wall_thickness_m / 2)
    nearest = float(np.min(cast_rays(np.asarray(pose[:2], float), angles_world, bounds,
                                     robot.sensor.range_m), initial=np.inf))
    occupied = sensed.grid.centre_of(np.argwhere(sensed.occupied))
    if len(occupied):
        offset = occupied - np.asarray(pose[:2], float)
        distance = np.hypot(offset[:, 0], offset[:, 1])
        bearing = np.arctan2(offset[:, 1], offset[:, 0]) - pose[2]
        bearing = np.mod(bearing + math.pi, 2.0 * math.pi) - math.pi
        half_cell = sensed.grid.resolution * math.sqrt(0.5)
        slack = (np.arcsin(np.minimum(1.0, half_cell / np.maximum(distance, 1e-9)))
                 + robot.sensor.fov_rad / max(robot.sensor.beams - 1, 1))
        in_view = robot.sensor.full_circle | (
            np.abs(bearing) <= robot.sensor.fov_rad / 2.0 - slack)
        in_view &= distance <= robot.sensor.range_m - half_cell
        if in_view.any():
            nearest = min(nearest, float(distance[in_view].min()))
    return nearest


class ScanView:
    """
    One accepted scan as the navigator reads it: its returns at once, the local problem lazily.

    Most scans only track the segment: whether a new return blocks it, how near the walls are,
    whether the goal (a later via point) may have come into view. The returns alone answer
    those (:meth:`blocks`, :meth:`clearance`, :meth:`may_be_reachable`); the full local problem
    (:func:`ehpf_ros.planning.local_problem.build_local_problem`, most of a tracking scan's time)
    is built on the first use of :attr:`problem`, and :attr:`build_ms` says what it cost.
    """

    def __init__(self, pose, angles_body: np.ndarray, ranges: np.ndarray, cleaned: np.ndarray,
                 range_min_m: float, robot: RobotModel, config: PlannerConfig,
                 recall: Recall | None = None):
        self.pose = pose
        self.recall = recall  # what earlier scans showed (build_local_problem)
        self.robot_xy = np.array(pose[:2], dtype=float)
        self.angles_world = angles_body + pose[2]
        self.cleaned = cleaned
        self.robot = robot
        self.config = config
        self.hits = hit_points(self.robot_xy, self.angles_world, cleaned)
        self._tree = cKDTree(self.hits) if len(self.hits) else None
        self._build = (pose, angles_body, ranges, range_min_m)
        self._problem: LocalProblem | None = None
        self.build_ms = 0.0

    @property
    def built(self) -> bool:
        """Whether the local problem has been built."""
        return self._problem is not None

    @property
    def problem(self) -> LocalProblem:
        """Return the scan's local problem, building it on first use."""
        if self._problem is None:
            started = time.perf_counter()
            pose, angles_body, ranges, range_min_m = self._build
            self._problem = build_local_problem(
                pose, angles_body, ranges, self.robot.sensor.range_m, self.robot.sensor.fov_rad,
                self.robot.radius_m, self.config.resolution_m, self.config.wall_margin_m,
                range_min_m, self.config.shadow_frontiers, self.config.shadow_clearance_m,
                self.recall)
            self.build_ms = (time.perf_counter() - started) * 1e3
        return self._problem

    def problem_with_margin(self, wall_margin_m: float) -> LocalProblem:
        """Return the scan's local problem with another wall margin [m] (built on each call)."""
        pose, angles_body, ranges, range_min_m = self._build
        return build_local_problem(
            pose, angles_body, ranges, self.robot.sensor.range_m, self.robot.sensor.fov_rad,
            self.robot.radius_m, self.config.resolution_m, wall_margin_m, range_min_m,
            self.config.shadow_frontiers, self.config.shadow_clearance_m, self.recall)

    def hit_distance(self, points) -> np.ndarray:
        """Return the distance [m] of each (x, y) point to the nearest return (inf if none)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self._tree is None:
            return np.full(len(points), math.inf)
        return self._tree.query(points)[0]

    def clearance(self) -> float:
        """Return the distance [m] between the robot's edge and the nearest return."""
        return float(self.hit_distance(self.robot_xy)[0]) - self.robot.radius_m

    def blocks(self, segment: np.ndarray) -> bool:
        """
        Return whether a return of this scan blocks the (remaining) segment.

        Blocked when some point of the segment comes closer to a return than the robot radius,
        or than the segment's start already is (a robot brushing a wall may still drive away
        from it).
        """
        points = np.asarray(segment, dtype=float).reshape(-1, 2)
        if len(points) == 0 or self._tree is None:
            return False
        resolution = self.config.resolution_m
        samples = np.vstack([line_samples(a, b, resolution)
                             for a, b in zip(points[:-1], points[1:])]) if len(points) > 1 \
            else points
        d = self.hit_distance(samples)
        limit = min(self.robot.radius_m, d[0] - resolution / 2)
        return bool(np.any(d < limit))

    def may_be_reachable(self, point) -> bool:
        """
        Return False only if ``point`` cannot lie in the local problem's reachable cells.

        Reachable cells are sensed: the robot's own disk, or swept cells, whose centre lies
        inside a wedge between two adjacent beams that both reach past it
        (:func:`ehpf_ros.planning.local_problem.sweep`). So, allowing for the half cell diagonal
        between a point and its cell centre, a point beyond the range, or one that no beam at most
        a wedge and a half off its bearing reaches, is not reachable, unless earlier scans saw it
        free (``recall``). True means: build the problem and ask it.
        """
        slack = self.config.resolution_m * math.sqrt(0.5)
        offset = np.asarray(point, dtype=float).reshape(2) - self.robot_xy
        distance = float(np.hypot(offset[0], offset[1]))
        if distance <= self.robot.radius_m + slack:
            return True
        if distance >= self.robot.sensor.range_m + slack:
            return False
        if self.recall is not None and self.recall(np.reshape(point, (1, 2)))[0][0]:
            return True
        start = np.sort(np.mod(self.angles_world, 2.0 * math.pi))
        width = np.mod(np.roll(start, -1) - start, 2.0 * math.pi)
        increment = float(np.median(width[width > 0.0])) if np.any(width > 0.0) else math.pi
        window = MAX_WEDGE_INCREMENTS * increment + math.asin(min(1.0, slack / distance)) + 1e-9
        off_bearing = np.abs(wrap_angle(self.angles_world - math.atan2(offset[1], offset[0])))
        reach = np.where(np.isnan(self.cleaned), 0.0,
                         np.minimum(self.cleaned, self.robot.sensor.range_m))
        return bool(np.any(reach[off_bearing <= window] >= distance - slack))


class Navigator:
    """
    The planner's decisions, one scan at a time (see the module docstring).

    ``attempt`` is 1-based. Between attempts the caller resets the world, then calls
    :meth:`wait_for_route` and :meth:`begin_attempt` (with the evolved route, or None).
    """

    def __init__(self, robot: RobotModel, config: NavigatorConfig = NavigatorConfig()):
        self.robot = robot
        self.config = config
        self.sensed = SensedMap.covering(robot.bounds, config.planner.resolution_m)
        self.clearance = Clearance(robot.radius_m, config.planner.wall_margin_m,
                                   config.hard_margin_m, config.check_margin_m)
        self.proven = ProvenPaths()  # driven paths that reached the goal, over all attempts
        self._route_controller = replace(config.controller, lookahead_m=min(
            config.controller.lookahead_m, ROUTE_LOOKAHEAD_M))
        self.attempt = 1
        self.state = PlannerState.WAITING
        self.message = 'waiting for the first scan'
        self.goal: np.ndarray | None = None
        self.last_stamp_s: float | None = None
        self._published: tuple[PlannerState, str] | None = None
        self.scans_used = 0  # accepted scans, over all attempts
        self.problems_built = 0  # of those, the scans whose full local problem was built
        self._status_stamp_s = -math.inf
        self.bets_lost = 0  # bets given up over the attempts so far (RouteFollower)
        self._start_attempt(None)
        refusal = self._goal_problem(np.asarray(robot.goal, dtype=float))
        if refusal:
            self._refuse_goal(refusal)
        else:
            self.goal = np.asarray(robot.goal, dtype=float)

    # --- attempt bookkeeping ------------------------------------------------------------

    def _start_attempt(self, route: np.ndarray | None):
        self._start_following(route)
        self.segment: np.ndarray | None = None
        self.segment_to_goal = False
        self.progress = 0
        self.best_remaining_m = math.inf
        self.progress_stamp_s: float | None = None
        self.path: list[np.ndarray] = []
        self.projected: list[np.ndarray] = []
        self.visited: list[np.ndarray] = []
        self.dead_ends: list[np.ndarray] = []
        self.local_fields = 0
        self.fields_before_goal_in_view: int | None = None
        self.turn_to: float | None = None
        self.turns = 0
        self.known = HitMemory()  # the returns of this attempt's scans

    @property
    def route(self) -> np.ndarray | None:
        """Return the route being followed (M, 2), None while exploring."""
        return self.follower.route

    @property
    def route_replans(self) -> int:
        """Return how often this attempt's route was replanned on the way."""
        return self.follower.record.replans

    def add_proven_path(self, path) -> bool:
        """Keep a driven path that reached the goal (from the optimiser's memory, say)."""
        return self.proven.add(path)

    @property
    def path_length_m(self) -> float:
        """Return the length [m] driven so far in this attempt (along the scan poses)."""
        return path_length(np.array(self.path)) if len(self.path) > 1 else 0.0

    @property
    def driven_path(self) -> np.ndarray:
        """Return the (N, 2) positions of this attempt at its scans."""
        return np.array(self.path, dtype=float).reshape(-1, 2)

    @property
    def projected_points(self) -> np.ndarray:
        """Return this attempt's q_p (K, 2) in the order they were set."""
        return np.array(self.projected, dtype=float).reshape(-1, 2)

    @property
    def more_attempts(self) -> bool:
        """Whether an attempt follows the current one."""
        return self.attempt < self.config.attempts

    def status(self, stamp_s: float) -> PlannerStatus:
        """Return the current status, stamped ``stamp_s``."""
        distance = (float(np.linalg.norm(self.goal - self.path[-1]))
                    if self.goal is not None and self.path else math.nan)
        record = self.follower.record
        return PlannerStatus(state=self.state, attempt=self.attempt, stamp_s=stamp_s,
                             message=self.message, distance_to_goal_m=distance,
                             local_fields=self.local_fields, path_length_m=self.path_length_m,
                             attempts=self.config.attempts,
                             route_kind=record.kind.value if record.kind else '',
                             bets=record.bets, bets_abandoned=record.bets_abandoned,
                             routes_refused=record.refused,
                             best_length_m=self.proven.best_length_m,
                             abandoned_at=tuple(record.abandoned_at))

    def _set(self, state: PlannerState, message: str):
        self.state, self.message = state, message

    def _report(self, step: Step, stamp_s: float, force: bool = False):
        """Add the status to the step on a change of state or message, or once a period."""
        now = (self.state, self.message)
        if force or now != self._published or stamp_s - self._status_stamp_s >= STATUS_PERIOD_S:
            step.statuses.append(self.status(stamp_s))
            self._published = now
            self._status_stamp_s = stamp_s

    # --- the goal -----------------------------------------------------------------------

    def _goal_problem(self, goal: np.ndarray) -> str:
        """Return why a goal cannot be accepted, or '' if it can."""
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            return f'goal {goal.tolist()} is not a finite (x, y)'
        x0, y0, x1, y1 = self.robot.bounds
        if not (x0 < goal[0] < x1 and y0 < goal[1] < y1):
            return (f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies outside the bounds '
                    f'[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}]')
        inside = self.robot.wall_thickness_m / 2.0 + self.robot.radius_m
        edge = min(goal[0] - x0, x1 - goal[0], goal[1] - y0, y1 - goal[1])
        if edge <= inside:
            return (f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies inside the outer wall for the '
                    f'robot: {edge:.2f} m from the bounds, needs more than {inside:.2f} m')
        if self.sensed.occupied.any():
            distance = float(self.sensed.distance_function()(goal[None])[0])
            if distance <= self.robot.radius_m:
                return (f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies inside a sensed obstacle '
                        f'for the robot: {distance:.2f} m from it, radius '
                        f'{self.robot.radius_m:g} m')
        return ''

    def _start_following(self, route: np.ndarray | None):
        """Offer a route (None: the known way, if any) to a new follower for this goal."""
        joint = self.config.route_align_rad
        self.follower = RouteFollower(
            self.sensed, self.clearance, self.proven,
            self.goal if self.goal is not None else self.robot.goal, self.config.route_mode,
            self.config.explore_budget, self.config.max_bets,
            joint if joint is not None else math.pi, self.config.controller.max_linear_mps,
            self.bets_lost)
        self.follower.offer(route)

    def _refuse_goal(self, reason: str):
        self.goal = None
        self._set(PlannerState.INVALID_INPUT, f'goal refused: {reason}; stopped, waiting '
                  'for a valid goal_pose')

    def set_goal(self, goal_xy, stamp_s: float) -> Step:
        """
        Take a new goal: plan towards it from where the robot stands, in the same attempt.

        A goal outside the bounds, not finite, or inside an obstacle known so far (the outer
        walls, sensed walls) is refused: INVALID_INPUT, the robot stops until a valid goal.
        """
        step = Step()
        goal = np.asarray(goal_xy, dtype=float).reshape(-1)
        reason = self._goal_problem(goal)
        if reason:
            self._refuse_goal(reason)
            step.logs.append(('error', self.message))
        else:
            if self.goal is None or not np.allclose(goal, self.goal):
                self.proven = ProvenPaths()  # they led to another goal
                self.bets_lost = 0
            self.goal = goal
            self.segment, self.turn_to = None, None
            self._start_following(None)
            self.dead_ends = []
            self._set(PlannerState.PLANNING, f'new goal ({goal[0]:.2f}, {goal[1]:.2f})')
            step.logs.append(('info', self.message))
        self._report(step, stamp_s, force=True)
        return step

    # --- between attempts ---------------------------------------------------------------

    def wait_for_route(self, stamp_s: float) -> Step:
        """Say that the world was reset and the evolved route is awaited."""
        step = Step()
        self._set(PlannerState.WAITING_FOR_ROUTE,
                  f'attempt {self.attempt} done: waiting for the evolved route')
        self._report(step, stamp_s, force=True)
        return step

    def begin_attempt(self, route: np.ndarray | None, stamp_s: float) -> Step:
        """
        Start the next attempt, following ``route`` (M, 2) via points, or the known way.

        The route is taken up on the attempt's first scan, if it passes the clearance check
        there; without one (None, or not a finite polyline of two points or more) the attempt
        follows the known way when an earlier attempt reached the goal, and explores as
        attempt 1 did otherwise.
        """
        step = Step()
        if route is not None:
            route = np.asarray(route, dtype=float).reshape(-1, 2)
            if len(route) < 2 or not np.all(np.isfinite(route)):
                step.logs.append(('warn', f'ignoring an evolved route of {len(route)} points '
                                  'that is not a finite polyline'))
                route = None
        self.bets_lost += self.follower.record.bets_abandoned
        self.attempt += 1
        self.goal = np.asarray(self.robot.goal if self.goal is None else self.goal, float)
        self._start_attempt(route)
        if route is not None:
            text = (f'attempt {self.attempt}: following an evolved route of {len(route)} via '
                    f'points ({path_length(route):.2f} m)')
        elif self.proven:
            text = (f'attempt {self.attempt}: no evolved route, following the known way '
                    f'(best proven {self.proven.best_length_m:.2f} m)')
        else:
            text = f'attempt {self.attempt}: no route, exploring as in attempt 1'

        self._set(PlannerState.PLANNING, text)
        step.logs.append(('info', text))
        self._report(step, stamp_s, force=True)
        return step

    # --- one scan -----------------------------------------------------------------------

    def refuse(self, stamp_s: float, reason: str) -> Step:
        """Stop for one scan that cannot be used: INVALID_INPUT, zero command, a log line."""
        step = Step()
        if self.state in (PlannerState.PLANNING, PlannerState.DRIVING, PlannerState.STUCK,
                          PlannerState.WAITING, PlannerState.INVALID_INPUT):
            self._set(PlannerState.INVALID_INPUT, reason)
        step.logs.append(('warn', reason))
        self._report(step, stamp_s, force=True)
        return step

    def step(self, stamp_s: float, pose, angles_body, ranges, range_min_m: float = 0.0) -> Step:
        """
        Answer one scan taken at ``pose`` at simulated time ``stamp_s`` with one command.

        Refused, with INVALID_INPUT, a log line and a zero command, but never raising: a scan
        with a non-finite stamp or not newer than the last one used, a non-finite pose or one
        more than :data:`POSE_BOUNDS_SLACK_M` outside the bounds, a malformed scan (no beams,
        lengths that disagree, beams in fewer than two directions, no valid beam), and a scan
        without a single return where a known wall lies in view within the range.
        """
        stamp_s = float(stamp_s)
        if not math.isfinite(stamp_s):
            return self.refuse(self.last_stamp_s or 0.0, f'scan stamped {stamp_s} s: not a '
                               'finite time; ignored, stopping')
        if self.last_stamp_s is not None and not stamp_s > self.last_stamp_s:
            return self.refuse(stamp_s, f'scan stamped {stamp_s:.3f} s is not newer than the '
                               f'last one used ({self.last_stamp_s:.3f} s): ignored, stopping')
        try:
            pose = tuple(float(v) for v in pose)
        except (TypeError, ValueError):
            pose = (math.nan,) * 3
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            return self.refuse(stamp_s, f'odometry at {stamp_s:.3f} s is not a finite pose '
                               f'{pose}: scan ignored, stopping')
        xmin, ymin, xmax, ymax = self.robot.bounds
        if not (xmin - POSE_BOUNDS_SLACK_M <= pose[0] <= xmax + POSE_BOUNDS_SLACK_M
                and ymin - POSE_BOUNDS_SLACK_M <= pose[1] <= ymax + POSE_BOUNDS_SLACK_M):
            return self.refuse(stamp_s, f'odometry at {stamp_s:.3f} s puts the robot at '
                               f'({pose[0]:.6g}, {pose[1]:.6g}), outside the workspace '
                               f'{self.robot.bounds}: scan ignored, stopping')
        started = time.perf_counter()
        try:
            angles_body, ranges = check_scan(angles_body, ranges)
        except ScanError as error:
            return self.refuse(stamp_s, f'scan at {stamp_s:.3f} s refused: {error}; stopping')
        if len(np.unique(np.mod(angles_body, 2.0 * math.pi))) < 2:
            return self.refuse(stamp_s, f'scan at {stamp_s:.3f} s refused: its beams span no '
                               'field of view (fewer than two directions); stopping')
        cleaned = clean_ranges(ranges, range_min_m, self.robot.sensor.range_m)
        if np.isnan(cleaned).all():
            return self.refuse(stamp_s, f'scan at {stamp_s:.3f} s refused: no valid beam among '
                               f'the {len(cleaned)} of the scan (all NaN); stopping')
        view = ScanView(pose, angles_body, ranges, cleaned, range_min_m, self.robot,
                        self.config.planner, recall=self.sensed.recall)
        if len(view.hits) == 0:
            nearest = expected_return(self.robot, pose, view.angles_world, self.sensed)
            if nearest < self.robot.sensor.range_m - EXPECTED_RETURN_SLACK_M:
                return self.refuse(
                    stamp_s, f'scan at {stamp_s:.3f} s refused: no beam returned, yet a known '
                    f'wall lies {nearest:.2f} m away in view (range '
                    f'{self.robot.sensor.range_m:g} m): sensor fault? stopping')
        scan_ms = (time.perf_counter() - started) * 1e3
        self.last_stamp_s = stamp_s
        self.sensed.add_scan(pose[:2], view.angles_world, cleaned, self.robot.sensor.range_m)
        step = Step(accepted=True)
        if self.state in (PlannerState.GOAL_REACHED, PlannerState.UNREACHABLE,
                          PlannerState.FINISHED, PlannerState.WAITING_FOR_ROUTE) \
                or self.goal is None:
            self._report(step, stamp_s)
            return step
        xy = np.array(pose[:2])
        if not self.path or np.linalg.norm(xy - self.path[-1]) > MIN_PATH_STEP_M:
            self.path.append(xy)
        self._drive(step, stamp_s, pose, view)
        self.known.add(view.hits)
        self.scans_used += 1
        self.problems_built += view.built
        # The scan's own reading, and the local problem if this step needed one.
        step.times = replace(step.times, local_problem_ms=scan_ms + view.build_ms)
        self._report(step, stamp_s, force=step.attempt_ended)
        return step

    # --- planning and driving -----------------------------------------------------------

    def _drive(self, step: Step, stamp_s: float, pose, view: ScanView):
        xy = np.array(pose[:2])
        distance = float(np.linalg.norm(self.goal - xy))
        if distance <= self.config.goal_tolerance_m:
            self._end(step, stamp_s, PlannerState.GOAL_REACHED,
                      f'goal reached in attempt {self.attempt}: {self.path_length_m:.2f} m, '
                      f'{self.local_fields} local fields')
            return
        if distance <= self.robot.sensor.range_m and len(view.hits):
            to_wall = float(view.hit_distance(self.goal)[0])
            if to_wall < self.robot.radius_m:
                self._end(step, stamp_s, PlannerState.UNREACHABLE,
                          f'goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}) lies {to_wall:.2f} m '
                          f'from a sensed wall, inside the robot radius: unreachable, stopped')
                return
        if self.turn_to is not None:
            if abs(wrap_angle(self.turn_to - pose[2])) > TURN_TOLERANCE_RAD:
                turn = math.copysign(self.config.controller.max_angular_radps,
                                     wrap_angle(self.turn_to - pose[2]))
                step.command = (0.0, turn)
                if self.state is PlannerState.INVALID_INPUT:  # good input again: say so
                    if self.segment is None:
                        self._set(PlannerState.PLANNING, 'turning to look')
                    else:
                        self._set(PlannerState.DRIVING, self._driving_text())
                return
            self.turn_to = None
            if self.segment is not None:  # aligned with a new segment: its time starts now
                self.progress_stamp_s = stamp_s

        if self.follower.pending:
            step.logs.extend(self.follower.begin(xy, self.driven_path))
        if self.follower.active:
            self._drive_route(step, stamp_s, pose, view)
            if self.follower.active:
                return
        why = self._replan_reason(stamp_s, pose, view)
        if why == 'stuck':
            self._report(step, stamp_s)
        if why == 'q_p reached' and self._look_along_the_way_on(step, pose, view):
            return
        if why is not None:
            if goal_enclosed(self.sensed, xy, self.goal, self.robot.radius_m,
                             self.robot.wall_thickness_m):
                self._unreachable(step, stamp_s, xy,
                                  f'goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}) is enclosed '
                                  'by sensed walls: no way through known or unknown space from '
                                  f'({xy[0]:.2f}, {xy[1]:.2f}): unreachable, stopped')
                return
            if not self._plan(step, stamp_s, pose, view, why):
                return
            if self._align_with_segment(step, pose):
                return
        clearance = view.clearance()
        command = track(pose, self.segment, self.progress, clearance, self.config.controller)
        self.progress = command.progress
        step.command = (command.linear_mps, command.angular_radps)
        if self.state is not PlannerState.DRIVING:
            self._set(PlannerState.DRIVING, self._driving_text())

    def _drive_route(self, step: Step, stamp_s: float, pose, view: ScanView):
        """Drive the route stretch by stretch; replan it where blocked, stuck or too long."""
        follower = self.follower
        xy = np.array(pose[:2])
        way = follower.budget_exceeded(xy, self.path_length_m, self.driven_path, stamp_s)
        if way is not None:
            step.logs.extend(follower.abandon(xy, way))
            self.segment = None
        elif follower.blocked(view, xy):
            step.logs.extend(follower.replan(xy, self.path_length_m, self.driven_path,
                                             'a newly seen wall blocks the route ahead'))
            self.segment = None
        elif self.segment is not None and self._stalled(stamp_s, xy):
            self._report(step, stamp_s)
            step.logs.extend(follower.replan(xy, self.path_length_m, self.driven_path,
                                             'no progress along the route'))
            self.segment = None
        if not follower.active:
            return
        if self.segment is not None and follower.reached(xy):
            self.segment = None
        if self.segment is None:
            self._new_segment(follower.stretch(xy), stamp_s, to_goal=False)
            step.segment = self.segment
            self._set(PlannerState.DRIVING, self._driving_text())
            if self._align_with_segment(step, pose):
                return
        # Pure pursuit cuts inside a curve by up to about the look-ahead: along a driven path,
        # which passed walls closely, a shorter one keeps to it.
        command = track(pose, self.segment, self.progress, view.clearance(),
                        self._route_controller)
        self.progress = command.progress
        step.command = (command.linear_mps, command.angular_radps)
        if self.state is not PlannerState.DRIVING:
            self._set(PlannerState.DRIVING, self._driving_text())

    def _new_segment(self, segment: np.ndarray, stamp_s: float, to_goal: bool):
        self.segment = segment
        self.segment_to_goal = to_goal
        self.progress = 0
        self.best_remaining_m = path_length(segment)
        self.progress_stamp_s = stamp_s

    def _stalled(self, stamp_s: float, xy) -> bool:
        """Whether the segment has not got shorter for ``progress_timeout_s``; say so if so."""
        remaining = path_length(np.vstack([xy, self.segment[self.progress + 1:]]))
        if remaining < self.best_remaining_m - PROGRESS_STEP_M:
            self.best_remaining_m, self.progress_stamp_s = remaining, stamp_s
            return False
        if stamp_s - self.progress_stamp_s <= self.config.progress_timeout_s:
            return False
        self._set(PlannerState.STUCK,
                  f'no progress for {self.config.progress_timeout_s:g} s towards '
                  f'({self.segment[-1][0]:.2f}, {self.segment[-1][1]:.2f}): trying another '
                  + ('way' if self.follower.active else 'frontier'))
        return True

    def _unreachable(self, step: Step, stamp_s: float, xy, message: str):
        """End the attempt UNREACHABLE, unless a proven path shows a way: then take that."""
        if self.proven:
            step.logs.extend(self.follower.replan(
                xy, self.path_length_m, self.driven_path,
                'exploring found no way on, but an earlier attempt reached the goal'))
            if self.follower.active:
                self.segment = None
                return
        self._end(step, stamp_s, PlannerState.UNREACHABLE, message)

    def _align_with_segment(self, step: Step, pose) -> bool:
        """
        Turn on the spot towards a new segment that starts far off the heading; True if so.

        Pure pursuit drives off with a heading error up to the controller's turn-in-place
        angle, on an arc that bulges beside the segment by up to r (1 - cos e), r = l / (2 sin
        e) for the look-ahead l (7 cm at 50 degrees, 0.3 m): into the wall margin beside a
        door. Turned to within ``align_rad`` first (10 degrees), it stays below 1.5 cm.
        Along a route the bound is ``route_align_rad`` (20 degrees): its segments continue
        one another along the evolved route, and turning on the spot at every slight joint
        made the later attempts wander (two_walls conservative at 10 degrees: 12.31 then
        12.55 m; at 20: 12.34, 12.34 m).
        """
        align = self.config.align_rad if self.route is None else self.config.route_align_rad
        if align is None:
            return False
        ahead = lookahead_point(self.segment, 0, self.segment[0],
                                self.config.controller.lookahead_m)
        offset = ahead - np.asarray(pose[:2], dtype=float)
        if np.hypot(*offset) < 1e-9:
            return False
        bearing = math.atan2(offset[1], offset[0])
        if abs(wrap_angle(bearing - pose[2])) <= align:
            return False
        self.turn_to = bearing
        step.command = (0.0, math.copysign(self.config.controller.max_angular_radps,
                                           wrap_angle(bearing - pose[2])))
        return True

    def _look_along_the_way_on(self, step: Step, pose, view: ScanView) -> bool:
        """
        At q_p, turn a narrow sensor towards the way on round what is known; True if turning.

        As the offline first attempt does (:func:`ehpf_ros.planning.local_planner.way_on_yaw`): the
        next scan then looks where the known geometry says the way goes, not back the way
        the last stretch of the segment happened to come. Not while following a route, whose
        via points say where to go.
        """
        if self.robot.sensor.full_circle or self.route is not None:
            return False
        yaw = way_on_yaw(np.vstack([self.known.points, view.hits]), self.goal, self.segment,
                         self.robot.radius_m, self.robot.bounds)
        if abs(wrap_angle(yaw - pose[2])) <= TURN_TOLERANCE_RAD:
            return False
        self.turn_to = yaw
        self.segment = None
        self._set(PlannerState.PLANNING, 'q_p reached: turning to look along the way on')
        step.command = (0.0, math.copysign(self.config.controller.max_angular_radps,
                                           wrap_angle(yaw - pose[2])))
        return True

    def _driving_text(self) -> str:
        target = self.segment[-1]
        kind = 'the goal' if self.segment_to_goal else 'q_p'
        return (f'driving to {kind} ({target[0]:.2f}, {target[1]:.2f}), local field '
                f'{self.local_fields}')

    def _replan_reason(self, stamp_s: float, pose, view: ScanView) -> str | None:
        """Return why a new segment is needed now, or None to go on along this one."""
        if self.segment is None:
            return 'no segment yet'
        xy = np.array(pose[:2])
        # The segment to the goal ends with the attempt (goal_tolerance_m), not with a new field.
        if not self.segment_to_goal and \
                np.linalg.norm(self.segment[-1] - xy) <= self.config.waypoint_tolerance_m:
            return 'q_p reached'
        ahead = np.vstack([xy, self.segment[self.progress + 1:]])
        if view.blocks(ahead):
            return 'a newly seen obstacle blocks the segment'
        if self.config.replan_in_view and not self.segment_to_goal and self._target_in_view(
                view):
            return 'the goal came into view'
        if self._stalled(stamp_s, xy):
            self.dead_ends.append(self.segment[-1].copy())
            return 'stuck'
        return None

    def _target_in_view(self, view: ScanView) -> bool:
        """
        Whether the goal is in view and reachable now.

        The local problem is built only when the beams leave that possible
        (:meth:`ScanView.may_be_reachable`).
        """
        return (np.linalg.norm(self.goal - view.robot_xy) <= self.robot.sensor.range_m
                and view.may_be_reachable(self.goal)
                and bool(view.problem.is_reachable(self.goal[None])[0]))

    def _plan(self, step: Step, stamp_s: float, pose, view: ScanView, why: str) -> bool:
        """
        Solve a local field for a new segment; return False if the robot must stand.

        The wall margin is a cost, not a wall. Where the plan at the wall margin is a detour
        (q_p not by the goal or the line of sight) or finds no way on (after turning to look,
        for a narrow sensor), the scan is planned on again at the hard margin, the least
        clearance the routes keep too; that plan is taken where it alone has a way on, where
        its q_p saves more than :data:`NARROW_GAIN_M` of eq. 6, or where the plan at the wall
        margin only gets closer to a passage (APPROACH) that the hard margin shows open to a
        frontier or the goal at no greater cost (a narrow way).
        """
        problem = view.problem
        xy = np.array(pose[:2])
        target, is_goal = self.goal, True
        excluded = arcs_near(problem, np.array(self.dead_ends), STUCK_RADIUS_M)
        visited = np.array(self.visited, dtype=float).reshape(-1, 2)

        def plan_with(excluded_arcs):
            return plan_on_problem(problem, target, visited, self.config.planner, excluded_arcs,
                                   self.known.points, self.robot.bounds)

        plan = plan_with(excluded)
        if plan.status is PlanStatus.NO_PATH and plan.projected is not None:
            step.plans.append(plan)
            self.dead_ends.append(np.array(plan.projected.xy))
            excluded = arcs_near(problem, np.array(self.dead_ends), STUCK_RADIUS_M)
            plan = plan_with(excluded)
        if plan.status is not PlanStatus.SEGMENT and excluded:
            # Every arc left led nowhere before: try them all again rather than give up.
            self.dead_ends = []
            plan = plan_with(())
        step.plans.append(plan)
        turn_first = not self.robot.sensor.full_circle and \
            (self.turns + 1) * self.robot.sensor.fov_rad <= 2.0 * math.pi + 1e-9
        narrow_margin = self.clearance.hard_margin_m
        detour = plan.status is not PlanStatus.SEGMENT or plan.projected.method not in (
            ProjectionMethod.GOAL, ProjectionMethod.LINE_OF_SIGHT)
        if (detour and not (plan.status is not PlanStatus.SEGMENT and turn_first)
                and narrow_margin < self.config.planner.wall_margin_m):
            wide_open = view.problem_with_margin(narrow_margin)
            narrow = plan_on_problem(wide_open, target, visited,
                                     replace(self.config.planner, wall_margin_m=narrow_margin),
                                     arcs_near(wide_open, np.array(self.dead_ends),
                                               STUCK_RADIUS_M),
                                     self.known.points, self.robot.bounds)
            if narrow.status is PlanStatus.SEGMENT and (
                    plan.status is not PlanStatus.SEGMENT
                    or narrow.projected.fitness < plan.projected.fitness - NARROW_GAIN_M
                    or (plan.projected.method is ProjectionMethod.APPROACH
                        and narrow.projected.method is not ProjectionMethod.APPROACH
                        and narrow.projected.fitness <= plan.projected.fitness)):
                step.plans.append(narrow)
                plan = narrow
                step.logs.append(('info', f'a narrow way, at the hard margin {narrow_margin:g} '
                                  f'm (the wall margin {self.config.planner.wall_margin_m:g} m '
                                  'leaves no way on, or a longer one)'))
        step.times = plan.times
        self.local_fields += sum(p.field is not None for p in step.plans)
        if plan.status is not PlanStatus.SEGMENT:
            if turn_first:
                self.turns += 1
                self.turn_to = wrap_angle(pose[2] + self.robot.sensor.fov_rad)
                self.segment = None
                self._set(PlannerState.PLANNING, 'no free frontier in view: turning to look')
                step.command = (0.0, math.copysign(self.config.controller.max_angular_radps,
                                                   1.0))
                return False
            self._unreachable(step, stamp_s, xy,
                              f'no free frontier left and the goal not in view after {why}: '
                              f'unreachable, stopped at ({xy[0]:.2f}, {xy[1]:.2f})')
            return False
        if self.local_fields > self.config.max_local_fields:
            self._unreachable(step, stamp_s, xy,
                              f'{self.local_fields} local fields without reaching the goal: '
                              f'given up as unreachable at ({xy[0]:.2f}, {xy[1]:.2f})')
            return False
        self.turns = 0
        goal_in_view = is_goal and plan.projected.method is ProjectionMethod.GOAL
        if goal_in_view and self.fields_before_goal_in_view is None:
            self.fields_before_goal_in_view = self.local_fields - (plan.field is not None)
        self._new_segment(plan.segment, stamp_s, to_goal=goal_in_view)
        self.projected.append(np.array(plan.projected.xy))
        self.visited.append(xy)
        step.segment = plan.segment
        step.logs.append(('debug', f'{why}: local field {self.local_fields}, q_p by '
                          f'{plan.projected.method.value} at ({plan.projected.xy[0]:.2f}, '
                          f'{plan.projected.xy[1]:.2f}), {plan.times.total_ms:.1f} ms'))
        self._set(PlannerState.DRIVING, self._driving_text())
        return True

    def _end(self, step: Step, stamp_s: float, state: PlannerState, message: str):
        """End the attempt: stop, say so; after the last attempt's goal, FINISHED too."""
        step.command = (0.0, 0.0)
        step.attempt_ended = True
        self.segment = None
        self._set(state, message)
        step.logs.append(('info' if state is PlannerState.GOAL_REACHED else 'error', message))
        if state is PlannerState.GOAL_REACHED:
            self.proven.add(self.driven_path)
        if state is PlannerState.GOAL_REACHED and not self.more_attempts:
            self._report(step, stamp_s, force=True)
            self._set(PlannerState.FINISHED,
                      f'all {self.config.attempts} attempts done: {message}')
