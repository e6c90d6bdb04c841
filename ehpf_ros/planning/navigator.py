"""
The planner's state machine without ROS: one scan in, one velocity command and the outputs out.

The ``planner`` node (:mod:`ehpf_ros.nodes.planner`) only converts messages and publishes;
every decision is taken here, so that tests can drive a :class:`Navigator` with the physics
world and its lidar directly. Feed it each scan with the pose of the same instant
(:meth:`Navigator.step`); it answers with exactly one command (zero when it stops, waits or
refuses the input), the statuses to publish, the local fields it solved and log lines.

What it knows of the world is what a robot would: its own radius, its sensor, the goal, the
outer bounds of the workspace (to refuse goals outside them). Never the walls: those it sees.

The parts, each in its own module:

- what it refuses (goals, poses, scans) and when the sensed walls enclose the goal:
  :mod:`ehpf_ros.planning.checks`;
- attempt 1, and any attempt without a route, explores with local fields:
  :mod:`ehpf_ros.planning.exploring`;
- from attempt 2 on it follows a route (:mod:`ehpf_ros.planning.route_following`): the
  optimiser's evolved one if it passes the clearance check on this map and beats the known way
  (:func:`ehpf_ros.learning.known_way.known_way`), else the known way; it drives the route
  stretch by stretch, and replaces it where a newly seen wall blocks it, where it makes no
  progress, or, for a bet on unseen space, once the bet would exceed its budget;
- progress along the segment and STUCK: :mod:`ehpf_ros.planning.progress`; pure pursuit
  between plans: :mod:`ehpf_ros.planning.control`; turning on the spot to look or to face a
  new segment: :mod:`ehpf_ros.planning.looking`;
- the status it reports: :mod:`ehpf_ros.planning.status`.

It stops at the goal (GOAL_REACHED), and with UNREACHABLE when no frontier is left or when,
before a plan, the walls sensed so far enclose the goal, unless an earlier attempt reached the
goal: then it takes the known way instead.

Poses are (x [m], y [m], yaw [rad]) in the odom (= world) frame; times are simulated seconds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field as dataclass_field, replace

import numpy as np

from ehpf_ros.learning.clearance import CHECK_MARGIN_M, Clearance, HARD_MARGIN_M, WALL_MARGIN_M
from ehpf_ros.learning.known_way import ProvenPaths
from ehpf_ros.learning.routes import Mode
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.checks import goal_problem, read_scan, Refusal
from ehpf_ros.planning.control import ControllerConfig
from ehpf_ros.planning.driving import Driver, motion_pose
from ehpf_ros.planning.exploring import (BACK_MARGIN_M, DEARER_M, Explorer, HORIZON,
                                         SWITCH_MARGIN_M)
from ehpf_ros.planning.local_planner import LocalPlan, PlannerConfig, StageTimes
from ehpf_ros.planning.progress import DrivenPath
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.route_following import polyline_or_none, RouteFollower
from ehpf_ros.planning.safety import back_up_command, guard, keeping_off
from ehpf_ros.planning.status import PlannerState, PlannerStatus, StatusThrottle
from ehpf_ros.world.model import path_length
from ehpf_ros.world.scan import LoneReturns

GOAL_TOLERANCE_M = 0.10  # [m] the goal counts as reached this close
WAYPOINT_TOLERANCE_M = 0.20  # [m] q_p (or a via point) counts as reached this close
PROGRESS_TIMEOUT_S = 5.0  # [s] simulated time without progress along a segment -> STUCK
MAX_LOCAL_FIELDS = 150  # local fields in one attempt before it is given up as UNREACHABLE
ALIGN_RAD = math.radians(10.0)  # [rad] a new segment this far off the heading is turned to first
ROUTE_ALIGN_RAD = math.radians(20.0)  # [rad] the same for a segment along a route
# A bet on unseen space is given up once the distance driven plus the known way on exceeds
# (1 + this) times the best proven length: the most a bet may cost, as a fraction.
EXPLORE_BUDGET = 0.25
MAX_BETS = 3  # routes through unseen space one attempt takes up at most
WAIT_SPACING_M = 0.1  # [m] stops this close to the last one count as the same wait
BACK_UP_AFTER_S = 1.0  # [s] held at a stop this long, the robot backs away from the return
BACK_UP_MPS = 0.1  # [m/s] the speed it backs away at
MAX_BACK_UPS = 3  # back-ups begun at one place after which the route there is given up
BACK_UP_PLACE_M = 0.3  # [m] back-ups begun this close to each other count as one place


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
    # [m] replan once the known way on from q_p has grown by this and the way through q_p
    # exceeds the best known one by as much (Explorer.off_the_known_way)
    replan_dearer_m: float = DEARER_M
    # Exploring, a new field is solved once this fraction of the sensor range has been driven
    # along a segment with more left (SegmentTracker.horizon_driven); 0: each segment to its
    # q_p, as in the paper.
    replan_horizon: float = HORIZON
    # [m] of eq. 5 a plan must save before it switches to another way: on that horizon over
    # driving on to the segment's q_p (Explorer.horizon_saving), on reaching q_p over the best
    # q_p ahead
    replan_switch_margin_m: float = SWITCH_MARGIN_M
    # [m] of eq. 5 a plan on the horizon must save to switch back to a way it switched from
    replan_back_margin_m: float = BACK_MARGIN_M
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
        self.attempt = 1
        self.state = PlannerState.WAITING
        self.message = 'waiting for the first scan'
        self.goal: np.ndarray | None = None
        self.last_stamp_s: float | None = None
        self._throttle = StatusThrottle()
        self.scans_used = 0  # accepted scans, over all attempts
        self.problems_built = 0  # of those, the scans whose full local problem was built
        self.bets_lost = 0  # bets given up over the attempts so far (RouteFollower)
        self._start_attempt(None)
        refusal = goal_problem(robot, self.sensed, np.asarray(robot.goal, dtype=float))
        if refusal:
            self._refuse_goal(refusal)
        else:
            self.goal = np.asarray(robot.goal, dtype=float)

    # --- attempt bookkeeping ------------------------------------------------------------

    def _start_attempt(self, route: np.ndarray | None):
        self._start_following(route)
        # When [s] the attempt began, from attempt 2 on (read_scan); None in attempt 1.
        self.attempt_began_s: float | None = None
        self.path = DrivenPath()  # this attempt at its scans: points (N, 2), length_m
        # Where the attempt stopped for a return in its way (x, y) [m], and the scans whose
        # command that check slowed or stopped (ehpf_ros.planning.safety).
        self.waits: list[tuple[float, float]] = []
        self.held_scans = 0
        self.lone = LoneReturns()  # spurious returns, left out of every scan (read_scan)
        self.noise_m = 0.0  # [m] the largest range noise of a scan so far (usable_ranges)
        self._stopped_since_s: float | None = None  # [s] held at a stop since, by the check
        self._backing = False  # backing away now
        self._back_up_at: tuple[float, float] | None = None  # where the last back-ups began
        self._back_ups = 0  # back-ups begun there
        self.explorer = Explorer(self.robot, self.config.planner, self.clearance.hard_margin_m,
                                 self.config.max_local_fields,
                                 self.config.replan_switch_margin_m,
                                 self.config.replan_back_margin_m)
        self.driver = Driver(self)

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

    @property
    def route(self) -> np.ndarray | None:
        """Return the route being followed (M, 2), None while exploring."""
        return self.follower.route

    def add_proven_path(self, path) -> bool:
        """
        Keep a driven path that reached the goal (from the optimiser's memory, say).

        An attempt after the first that is exploring for want of one (a planner started in the
        middle of a run, which hears the optimiser's proven path only once it runs) takes the
        known way from its next scan on, as an attempt begun without a route does.
        """
        added = self.proven.add(path)
        if added and self.attempt > 1 and not (self.follower.active or self.follower.pending):
            self.follower.offer(None)
        return added

    @property
    def projected_points(self) -> np.ndarray:
        """Return this attempt's q_p (K, 2) in the order they were set."""
        return np.array(self.explorer.projected, dtype=float).reshape(-1, 2)

    @property
    def local_fields(self) -> int:
        """Return the local fields solved in this attempt."""
        return self.explorer.local_fields

    @property
    def more_attempts(self) -> bool:
        """Whether an attempt follows the current one."""
        return self.attempt < self.config.attempts

    def status(self, stamp_s: float) -> PlannerStatus:
        """Return the current status, stamped ``stamp_s``."""
        distance = (float(np.linalg.norm(self.goal - self.path.last))
                    if self.goal is not None and len(self.path) else math.nan)
        record = self.follower.record
        return PlannerStatus(state=self.state, attempt=self.attempt, stamp_s=stamp_s,
                             message=self.message, distance_to_goal_m=distance,
                             local_fields=self.local_fields, path_length_m=self.path.length_m,
                             attempts=self.config.attempts,
                             route_kind=record.kind.value if record.kind else '',
                             bets=record.bets, bets_abandoned=record.bets_abandoned,
                             routes_refused=record.refused,
                             best_length_m=self.proven.best_length_m,
                             abandoned_at=tuple(record.abandoned_at),
                             waited_at=tuple(self.waits),
                             replanned_at=tuple(record.replanned_at))

    def set_state(self, state: PlannerState, message: str):
        """Say what the navigator does now (reported on the next step)."""
        self.state, self.message = state, message

    def report(self, step: Step, stamp_s: float, force: bool = False):
        """Add the status to the step on a change of state or message, or once a period."""
        if self._throttle.due(self.state, self.message, stamp_s, force):
            step.statuses.append(self.status(stamp_s))

    # --- the goal and the attempts ------------------------------------------------------

    def _refuse_goal(self, reason: str):
        self.goal = None
        self.set_state(PlannerState.INVALID_INPUT, f'goal refused: {reason}; stopped, waiting '
                       'for a valid goal_pose')

    def set_goal(self, goal_xy, stamp_s: float) -> Step:
        """
        Take a new goal: plan towards it from where the robot stands, in the same attempt.

        A goal outside the bounds, not finite, or inside an obstacle known so far (the outer
        walls, sensed walls) is refused: INVALID_INPUT, the robot stops until a valid goal.
        """
        step = Step()
        goal = np.asarray(goal_xy, dtype=float).reshape(-1)
        reason = goal_problem(self.robot, self.sensed, goal)
        if reason:
            self._refuse_goal(reason)
            step.logs.append(('error', self.message))
        else:
            if self.goal is None or not np.allclose(goal, self.goal):
                self.proven = ProvenPaths()  # they led to another goal
                self.bets_lost = 0
            self.goal = goal
            self.driver.stop()
            self._start_following(None)
            self.explorer.dead_ends = []
            self.set_state(PlannerState.PLANNING, f'new goal ({goal[0]:.2f}, {goal[1]:.2f})')
            step.logs.append(('info', self.message))
        self.report(step, stamp_s, force=True)
        return step

    def wait_for_route(self, stamp_s: float) -> Step:
        """Say that the world was reset and the evolved route is awaited."""
        step = Step()
        self.set_state(PlannerState.WAITING_FOR_ROUTE,
                       f'attempt {self.attempt} done: waiting for the evolved route')
        self.report(step, stamp_s, force=True)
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
        route, refusal = polyline_or_none(route)
        if refusal:
            step.logs.append(('warn', refusal))
        self.bets_lost += self.follower.record.bets_abandoned
        self.attempt += 1
        self.goal = np.asarray(self.robot.goal if self.goal is None else self.goal, float)
        self._start_attempt(route)
        began = math.nan if stamp_s is None else float(stamp_s)
        self.attempt_began_s = began if math.isfinite(began) else None
        if route is not None:
            text = (f'attempt {self.attempt}: following an evolved route of {len(route)} via '
                    f'points ({path_length(route):.2f} m)')
        elif self.proven:
            text = (f'attempt {self.attempt}: no evolved route, following the known way '
                    f'(best proven {self.proven.best_length_m:.2f} m)')
        else:
            text = f'attempt {self.attempt}: no route, exploring as in attempt 1'
        self.set_state(PlannerState.PLANNING, text)
        step.logs.append(('info', text))
        self.report(step, stamp_s, force=True)
        return step

    # --- one scan -----------------------------------------------------------------------

    def _count_back_up(self, step: Step, pose):
        """
        Count a back-up; the route that led to the same place :data:`MAX_BACK_UPS` times goes.

        Backing away and coming back along the same route is a loop: the route passes where
        the robot does not fit. Without it the attempt explores on from here with local fields,
        which keep their own margin from what the scan shows.
        """
        xy = (float(pose[0]), float(pose[1]))
        if self._back_up_at is not None and math.dist(self._back_up_at, xy) <= BACK_UP_PLACE_M:
            self._back_ups += 1
        else:
            self._back_up_at, self._back_ups = xy, 1
        if self._back_ups >= MAX_BACK_UPS and self.follower.active:
            step.logs.extend(self.follower.drop(
                xy, f'backed away {self._back_ups} times at ({xy[0]:.2f}, {xy[1]:.2f}) on the '
                'route: exploring on from here'))
            self._back_ups = 0

    def _guard(self, step: Step, pose, view, stamp_s: float):
        """
        Slow or stop the step's command where a return of the scan stands in its way.

        Returns of what moves (``view.moving``) are kept further off
        (:func:`keeping_off`).

        Held at a stop for :data:`BACK_UP_AFTER_S`, the robot backs away from the nearest
        return (as Nav2's BackUp recovery does), as far as the check allows, so that the next
        plan starts with room to turn.
        """
        distance = keeping_off(view.hit_distance, view.hits[view.moving])
        guarded = guard(pose, *step.command, distance, self.robot.radius_m)
        if guarded.fraction > 0.0:
            self._stopped_since_s = None
            self._backing = False
        elif self._stopped_since_s is None:
            self._stopped_since_s = stamp_s
        if not guarded.held:
            return
        self.held_scans += 1
        step.command = (guarded.linear_mps, guarded.angular_radps)
        if stamp_s - (self._stopped_since_s or stamp_s) >= BACK_UP_AFTER_S:
            away = back_up_command(pose, view.hits, BACK_UP_MPS)
            backed = guard(pose, *away, distance, self.robot.radius_m)
            if backed.linear_mps:
                if not self._backing:
                    self._count_back_up(step, pose)
                self._backing = True
                step.command = (backed.linear_mps, backed.angular_radps)
                self.set_state(PlannerState.DRIVING, 'backing away from a return in the way, '
                               f'{view.clearance():.2f} m from the robot')
                return
        if guarded.fraction == 0.0:
            xy = (float(pose[0]), float(pose[1]))
            if not self.waits or math.dist(self.waits[-1], xy) > WAIT_SPACING_M:
                self.waits.append(xy)
            self.set_state(PlannerState.DRIVING, 'waiting: a return stands in the way, '
                           f'{view.clearance():.2f} m from the robot')

    def refuse(self, stamp_s: float, reason: str) -> Step:
        """Stop for one scan that cannot be used: INVALID_INPUT, zero command, a log line."""
        step = Step()
        if self.state in (PlannerState.PLANNING, PlannerState.DRIVING, PlannerState.STUCK,
                          PlannerState.WAITING, PlannerState.INVALID_INPUT):
            self.set_state(PlannerState.INVALID_INPUT, reason)
        step.logs.append(('warn', reason))
        self.report(step, stamp_s, force=True)
        return step

    def step(self, stamp_s: float, pose, angles_body, ranges, range_min_m: float = 0.0,
             now_pose=None, noise_std_m: float = 0.0) -> Step:
        """
        Answer one scan taken at ``pose`` at simulated time ``stamp_s`` with one command.

        ``now_pose`` is the robot's newest pose (x [m], y [m], yaw [rad]) where odometry newer
        than the scan came while the scan was on its way; None (or not finite): ``pose``. What
        the scan shows is placed, and where to go decided, at ``pose``; the command is
        computed for the robot at ``now_pose`` (:meth:`Driver.drive`), and checked against the
        scan's returns from there, so that a scan that came late does not steer the robot as
        if it still stood where the scan was taken. ``noise_std_m`` [m] is the range noise of
        the scan as the sensor gave it (:func:`ehpf_ros.world.scan.usable_ranges` smoothed it):
        the map's telling of what moves allows for it.

        A scan :func:`ehpf_ros.planning.checks.read_scan` refuses is answered with
        INVALID_INPUT, a log line and a zero command, never by raising.
        """
        started = time.perf_counter()
        view = read_scan(self.robot, self.config.planner, self.sensed, stamp_s,
                         self.last_stamp_s, pose, angles_body, ranges, range_min_m,
                         self.attempt_began_s, self.lone, noise_std_m)
        if isinstance(view, Refusal):
            return self.refuse(view.stamp_s, view.reason)
        scan_ms = (time.perf_counter() - started) * 1e3
        stamp_s, pose = float(stamp_s), view.pose
        self.last_stamp_s = stamp_s
        self.sensed.add_scan(pose[:2], view.angles_world, view.cleaned, self.robot.sensor.range_m,
                             stamp_s, noise_std_m)
        self.noise_m = max(self.noise_m, float(noise_std_m))
        view.set_moving(self.sensed.motion.latest)
        step = Step(accepted=True)
        if self.state in (PlannerState.GOAL_REACHED, PlannerState.UNREACHABLE,
                          PlannerState.FINISHED, PlannerState.WAITING_FOR_ROUTE) \
                or self.goal is None:
            self.report(step, stamp_s)
            return step
        self.path.add(pose[:2])
        command_pose = motion_pose(pose, now_pose)
        self.driver.drive(step, stamp_s, pose, view, command_pose)
        self._guard(step, command_pose, view, stamp_s)
        self.scans_used += 1
        self.problems_built += view.built
        # The scan's own reading, and the local problem if this step needed one.
        step.times = replace(step.times, local_problem_ms=scan_ms + view.build_ms)
        self.report(step, stamp_s, force=step.attempt_ended)
        return step
