"""
Exploring with local fields: attempt 1, and any attempt without a route (the paper's 2.2).

On the first scan, on reaching q_p, when a newly seen return blocks the rest of the segment
(:meth:`ehpf_ros.planning.scan_view.ScanView.blocks`), when the goal comes into view, when the
returns seen since make the known way on from q_p to the goal dearer by more than
``replan_dearer_m`` and take q_p off the best known way (a wall that runs on past where q_p
hoped to round it: the cue on which D* Lite and the baseline replan,
:meth:`Explorer.off_the_known_way`), or after ``progress_timeout_s`` simulated seconds without
progress along it (STUCK: the frontiers near that q_p are excluded), and, beyond the paper,
once ``replan_horizon`` of the sensor range has been driven along a segment with more than as
much left (a receding horizon,
:meth:`ehpf_ros.planning.progress.SegmentTracker.horizon_driven`; a plan there that switches to
another way, more than :data:`HORIZON_SWITCH_RAD` off the direction to the segment's q_p, is
taken only if it saves more than ``replan_switch_margin_m``), the scan's local problem
is built, q_p chosen and the local field (eq. 3) solved for the segment
(:func:`ehpf_ros.planning.local_planner.plan_on_problem`). q_p is chosen with the returns of
every scan so far (:attr:`ehpf_ros.learning.sensed_map.SensedMap.returns`) and the outer walls,
so that the way round what has already been seen counts. On reaching q_p, a detour back the
way the segment came (more than :data:`HORIZON_SWITCH_RAD` off it) is taken only if it saves
the same margin over the best q_p ahead, and a narrow sensor first turns towards the way on
round what is known
(:func:`ehpf_ros.planning.local_planner.way_on_yaw`).

The wall margin is a cost, not a wall. Where the plan at the wall margin is a detour (q_p not by
the goal or the line of sight) or finds no way on (after turning to look, for a narrow sensor),
the scan is planned on again at the hard margin, the least clearance the routes keep too; that
plan is taken where it alone has a way on, where its q_p saves more than :data:`NARROW_GAIN_M`
of eq. 6, or where the plan at the wall margin only gets closer to a passage (APPROACH) that
the hard margin shows open to a frontier or the goal at no greater cost (a narrow way).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from ehpf_ros.planning.known_geometry import KnownGeometryCache
from ehpf_ros.planning.local_planner import (centred_in_gaps, LocalPlan, plan_on_problem, plan_to,
                                             PlannerConfig, PlanStatus, project_on_problem,
                                             way_on_yaw)
from ehpf_ros.planning.progress import SegmentTracker
from ehpf_ros.planning.projection import (approach_without_frontier, fitness_at, ProjectedPoint,
                                          ProjectionMethod)
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.scan_view import arcs_near, ScanView
from ehpf_ros.world.model import wrap_angle

STUCK_RADIUS_M = 0.4  # [m] arcs with a point this close to a q_p that led nowhere are excluded
# [m] of eq. 6 a plan at the hard margin must save to be taken over one at the wall margin:
# about a robot's width, so that only a way on, not a few centimetres, is worth the clearance.
NARROW_GAIN_M = 0.5
# [m] the known way on from q_p may grow, and the way through q_p exceed the best known one, by
# this before a new field is solved (default of NavigatorConfig.replan_dearer_m): about a
# robot's few widths, so that a wall seen a little longer does not, but one that closes the
# way does
DEARER_M = 1.0
# Of the sensor range driven along a segment after which a new field is solved (default of
# NavigatorConfig.replan_horizon). Driven to its end, a segment that rounds a wall seen only in
# part ends beside the wall, and the next runs along it; solved again every third of the range,
# the way bends towards the wall's end as more of the wall comes into view, as continuous
# replanning does. Tuned on the backslide suite's families (not on one world).
HORIZON = 0.33
# [m] of eq. 5 a plan must save before it switches to another way (default of
# NavigatorConfig.replan_switch_margin_m): on the receding horizon, over driving on through the
# segment's q_p; on reaching q_p, a detour back the way the segment came over the best q_p
# ahead. Where two ways round a wall cost about the same, the estimate of each swings by tens of
# centimetres from scan to scan, and taking whichever is ahead turned the robot to and fro; the
# margin keeps it on the way it chose. Tuned on the backslide suite's families: 0.5 m on the
# horizon held far_door_r18_fov360_53 to a way that was worse by more (attempt 1 1.22 -> 1.65)
# and put the suite's mean over 1.25; the turns back on reaching q_p saved 0.02-0.05 m.
SWITCH_MARGIN_M = 0.25
# [rad] a plan on the horizon whose q_p lies more than this off the direction to the segment's
# is a switch to another way (round the other end of a wall), which the margin above applies
# to; closer, it bends the way it is on, and is taken for any saving.
HORIZON_SWITCH_RAD = math.pi / 2.0
# [m] of eq. 5 a plan on the horizon must save to switch back to a way it switched from before
# (a q_p within STUCK_RADIUS_M of one left; default of NavigatorConfig.replan_back_margin_m).
# Each plan prices the way ahead with its own scan's guesses of where the walls it sees run on,
# the way back without those an earlier scan made there, so between two near-equal ways round
# a wall each switch can look worth the switch margin: two_walls with its scans 100 ms late
# turned five times at the second wall (18.89 m; 15.89 m with this margin). About a robot's few
# widths, as DEARER_M. On attempt 1 offline it changed one of the 120 worlds of
# backslide_suite(60, 0) and (60, 2) on time (far_door_r18_fov360_53 +0.185), and with the
# scans 100 ms late the same one of the 60 of (60, 0) (-0.204).
BACK_MARGIN_M = 1.0
HORIZON_DRIVEN = 'a receding horizon driven'  # the reason replan_reason gives for it
Q_P_REACHED = 'q_p reached'  # the reason replan_reason gives on reaching q_p
NO_SEGMENT = 'no segment yet'  # the reason replan_reason gives without a segment


class Outcome(enum.Enum):
    """What a plan on one scan leads to."""

    SEGMENT = 'segment'  # drive the plan's segment
    TURN = 'turn'  # no way on in view: turn by the field of view to look
    UNREACHABLE = 'unreachable'  # no way on at all, or too many local fields
    KEEP = 'keep'  # a plan on the receding horizon found no way on: drive on as planned


@dataclass(frozen=True)
class Decision:
    """The outcome of a plan, with its segment, the yaw to turn to, or why it ends."""

    outcome: Outcome
    plan: LocalPlan | None = None
    to_goal: bool = False  # the segment ends at the goal (q_p by GOAL)
    plans: tuple[LocalPlan, ...] = ()  # every plan solved for it, the one taken last
    logs: tuple[tuple[str, str], ...] = ()  # (level, text) lines it has to say
    turn_to: float | None = None  # [rad]
    message: str = ''


class Explorer:
    """One attempt's exploration: its q_p, the places it planned from, dead ends, the returns."""

    def __init__(self, robot: RobotModel, planner: PlannerConfig, hard_margin_m: float,
                 max_local_fields: int, switch_margin_m: float = SWITCH_MARGIN_M,
                 back_margin_m: float = BACK_MARGIN_M):
        self.robot = robot
        self.planner = planner
        self.hard_margin_m = hard_margin_m
        self.max_local_fields = max_local_fields
        self.switch_margin_m = switch_margin_m
        self.back_margin_m = back_margin_m
        self.projected: list[np.ndarray] = []  # q_p in the order they were set
        self.visited: list[np.ndarray] = []  # where each segment was planned from
        self.dead_ends: list[np.ndarray] = []  # q_p that led nowhere
        self.local_fields = 0
        self.fields_before_goal_in_view: int | None = None
        self.turns = 0  # turns by the field of view since the last plan with a way on
        self.way_on = None  # (q_p, the known way on from it to the goal [m] when chosen)
        self.known_cache = KnownGeometryCache()  # shared by the looks of one scan
        self.horizon_fields = 0  # of local_fields, those solved on the receding horizon
        self.ways_left: list[np.ndarray] = []  # the q_p a plan on the horizon switched from

    def replan_reason(self, tracker: SegmentTracker, stamp_s: float, xy, view: ScanView,
                      goal: np.ndarray, waypoint_tolerance_m: float, replan_in_view: bool,
                      progress_timeout_s: float, dearer_m: float,
                      horizon_m: float) -> str | None:
        """
        Return why a new segment is needed now, or None to go on along this one.

        ``dearer_m`` [m]: a new field is solved once the returns seen since q_p was chosen take
        it off the known way by more than this (:meth:`off_the_known_way`); ``horizon_m`` [m]:
        once this much of the segment has been driven
        (:meth:`SegmentTracker.horizon_driven`; 0: never).
        """
        if tracker.segment is None:
            return NO_SEGMENT
        # The segment to the goal ends with the attempt (goal_tolerance_m), not with a new field.
        if not tracker.to_goal and \
                np.linalg.norm(tracker.segment[-1] - xy) <= waypoint_tolerance_m:
            return Q_P_REACHED
        if view.blocks(tracker.remaining(xy)):
            return 'a newly seen obstacle blocks the segment'
        if replan_in_view and not tracker.to_goal and self.goal_in_view(view, goal):
            return 'the goal came into view'
        if not tracker.to_goal and self.way_on is not None and \
                self.off_the_known_way(view, goal, dearer_m):
            return 'the known way on from q_p grew dearer'
        if not tracker.to_goal and tracker.horizon_driven(xy, horizon_m):
            return HORIZON_DRIVEN
        if tracker.stalled(stamp_s, xy, progress_timeout_s):
            self.dead_ends.append(tracker.segment[-1].copy())
            return 'stuck'
        return None

    def off_the_known_way(self, view: ScanView, goal: np.ndarray, dearer_m: float) -> bool:
        """
        Whether the scans since q_p was chosen have taken it off the known way to the goal.

        Both by more than ``dearer_m`` [m]: the known way on from q_p has grown since it was
        chosen (a wall runs on past where q_p hoped to round it), and going through q_p is now
        longer than the best known way from the robot (q_p no longer lies on it). The second
        keeps a q_p whose way on grew with every other (more of a wall seen from its side):
        replanning then only turns the robot to and fro where two ways cost about the same.
        """
        q_p, chosen_m = self.way_on
        here_m, there_m = self.known_costs(view, goal, np.vstack([view.robot_xy, q_p]))
        through_m = float(np.linalg.norm(q_p - view.robot_xy)) + there_m
        return bool(there_m > chosen_m + dearer_m and through_m > here_m + dearer_m)

    def known_costs(self, view: ScanView, goal: np.ndarray, points) -> np.ndarray:
        """
        Return the lengths [m] of the known ways on from ``points`` (K, 2) to the goal, as now.

        The way round every return so far (:class:`KnownGeometry`, unknown space free, no wall
        continued): what the choice of q_p hoped for, without the guesses that only rank the
        arcs of one scan.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        known = self.known_cache.get(np.vstack([view.known_hits, view.hits]), goal,
                                     np.vstack([view.robot_xy, points]), self.robot.radius_m,
                                     bounds=self.robot.bounds)
        return known.cost_to_goal(points).astype(float)

    def goal_in_view(self, view: ScanView, goal: np.ndarray) -> bool:
        """
        Whether the goal is in view and reachable now.

        The local problem is built only when the beams leave that possible
        (:meth:`ScanView.may_be_reachable`).
        """
        return (np.linalg.norm(goal - view.robot_xy) <= self.robot.sensor.range_m
                and view.may_be_reachable(goal)
                and bool(view.problem.is_reachable(goal[None])[0]))

    def way_on_yaw(self, view: ScanView, goal: np.ndarray, segment: np.ndarray) -> float | None:
        """Return the yaw [rad] a narrow sensor looks along at q_p; None for a full circle."""
        if self.robot.sensor.full_circle:
            return None
        return way_on_yaw(np.vstack([view.known_hits, view.hits]), goal, segment,
                          self.robot.radius_m, self.robot.bounds)

    def plan(self, view: ScanView, pose, goal: np.ndarray, why: str,
             horizon: bool = False, reached: bool = False) -> Decision:
        """
        Solve a local field for a new segment, and decide what it leads to.

        ``horizon``: the plan is on the receding horizon, with a segment being driven. Where it
        finds no way on that segment is kept (KEEP), not turned from; its fields do not count
        towards the local fields after which the attempt is given up. ``reached``: the plan is
        on reaching the segment's q_p; a detour that turns back is taken only where it saves the
        margin (:meth:`_plan_on_ahead`).
        """
        plans: list[LocalPlan] = []
        logs: list[tuple[str, str]] = []
        problem = view.problem
        xy = np.array(pose[:2])
        excluded = arcs_near(problem, np.array(self.dead_ends), STUCK_RADIUS_M)
        visited = np.array(self.visited, dtype=float).reshape(-1, 2)

        def plan_with(excluded_arcs):
            return plan_on_problem(problem, goal, visited, self.planner, excluded_arcs,
                                   view.known_hits, self.robot.bounds,
                                   known_cache=self.known_cache)

        plan = plan_with(excluded)
        if plan.status is PlanStatus.NO_PATH and plan.projected is not None:
            plans.append(plan)
            self.dead_ends.append(np.array(plan.projected.xy))
            excluded = arcs_near(problem, np.array(self.dead_ends), STUCK_RADIUS_M)
            plan = plan_with(excluded)
        if plan.status is not PlanStatus.SEGMENT and excluded:
            # Every arc left led nowhere before: try them all again rather than give up.
            self.dead_ends = []
            plan = plan_with(())
        plans.append(plan)
        turn_first = not self.robot.sensor.full_circle and \
            (self.turns + 1) * self.robot.sensor.fov_rad <= 2.0 * math.pi + 1e-9
        detour = plan.status is not PlanStatus.SEGMENT or plan.projected.method not in (
            ProjectionMethod.GOAL, ProjectionMethod.LINE_OF_SIGHT)
        if (detour and not (plan.status is not PlanStatus.SEGMENT and turn_first)
                and self.hard_margin_m < self.planner.wall_margin_m):
            narrow = self._plan_narrow(view, goal, visited, plan)
            if narrow is not None and narrow.status is PlanStatus.SEGMENT:
                plans.append(narrow)
                plan = narrow
                logs.append(('info', f'a narrow way, at the hard margin {self.hard_margin_m:g} '
                             f'm (the wall margin {self.planner.wall_margin_m:g} m leaves no '
                             'way on, or a longer one)'))
        if plan.status is not PlanStatus.SEGMENT and not turn_first and not horizon:
            closer = self._plan_closer(view, goal, visited)
            if closer is not None:
                plans.append(closer)
                plan = closer
                logs.append(('info', 'no frontier in view: closer to the way on round what is '
                             'known'))
        if reached and plan.status is PlanStatus.SEGMENT:
            ahead = self._plan_on_ahead(view, goal, visited, plan, excluded)
            if ahead is not None:
                ahead, saves_m = ahead
                logs.append(('debug', f'{why}: the q_p that turned back, another way, saved '
                             f'{saves_m:.2f} m of eq. 5 (at most {self.switch_margin_m:g} m): '
                             'on ahead instead'))
                plans.append(ahead)
                plan = ahead
        solved = sum(p.has_field for p in plans)
        self.local_fields += solved
        said = {'plans': tuple(plans), 'logs': tuple(logs)}
        if horizon:
            self.horizon_fields += solved
            if plan.status is not PlanStatus.SEGMENT:
                return Decision(Outcome.KEEP, plan, **said)
            kept = self.projected[-1]
            if turn_between(xy, kept, plan.projected.xy) > HORIZON_SWITCH_RAD:  # another way
                saves_m = self.horizon_saving(view, goal, visited, plan, kept)
                back = self._a_way_left(plan.projected.xy)
                margin_m = self.back_margin_m if back else self.switch_margin_m
                if saves_m <= margin_m:
                    logs.append(('debug', f'{why}: q_p kept; the new one, another way'
                                 + (', one left before,' if back else '') + f' saves '
                                 f'{saves_m:.2f} m of eq. 5 (at most {margin_m:g} m)'))
                    return Decision(Outcome.KEEP, plan, plans=tuple(plans), logs=tuple(logs))
                self.ways_left.append(np.array(kept))
        if plan.status is not PlanStatus.SEGMENT:
            if turn_first:
                self.turns += 1
                return Decision(Outcome.TURN, plan, **said,
                                turn_to=wrap_angle(pose[2] + self.robot.sensor.fov_rad))
            return Decision(Outcome.UNREACHABLE, plan, **said, message=(
                f'no free frontier left and the goal not in view after {why}: unreachable, '
                f'stopped at ({xy[0]:.2f}, {xy[1]:.2f})'))
        if self.local_fields - self.horizon_fields > self.max_local_fields:
            return Decision(Outcome.UNREACHABLE, plan, **said, message=(
                f'{self.local_fields} local fields without reaching the goal: given up as '
                f'unreachable at ({xy[0]:.2f}, {xy[1]:.2f})'))
        self.turns = 0
        to_goal = plan.projected.method is ProjectionMethod.GOAL
        if to_goal and self.fields_before_goal_in_view is None:
            self.fields_before_goal_in_view = self.local_fields - plan.has_field
        self.projected.append(np.array(plan.projected.xy))
        self.visited.append(xy)
        q_p = np.array(plan.projected.xy)
        self.way_on = None if to_goal else (q_p, float(self.known_costs(view, goal, q_p)[0]))
        logs.append(('debug', f'{why}: local field {self.local_fields}, q_p by '
                     f'{plan.projected.method.value} at ({plan.projected.xy[0]:.2f}, '
                     f'{plan.projected.xy[1]:.2f}), {plan.times.total_ms:.1f} ms'))
        return Decision(Outcome.SEGMENT, plan, to_goal=to_goal, plans=tuple(plans),
                        logs=tuple(logs))

    def _a_way_left(self, q_p) -> bool:
        """Return whether ``q_p`` lies within STUCK_RADIUS_M of a q_p the horizon switched from."""
        if not self.ways_left:
            return False
        return bool(np.min(np.linalg.norm(np.asarray(self.ways_left) - np.asarray(q_p), axis=1))
                    <= STUCK_RADIUS_M)

    def horizon_saving(self, view: ScanView, goal: np.ndarray, visited: np.ndarray,
                       plan: LocalPlan, kept_xy) -> float:
        """
        Return what [m] the plan's q_p saves over driving on through ``kept_xy``, the segment's.

        (On reaching q_p, ``kept_xy`` is the best q_p ahead instead: :meth:`_plan_on_ahead`.)

        Both scored by eq. 5 with this scan's terms (:func:`fitness_at`): the distance from the
        robot, the way on round what is known, the visited penalty.
        """
        new, kept = fitness_at(view.problem, goal, visited, self.planner.ga,
                               np.vstack([plan.projected.xy, kept_xy]),
                               view.known_hits, self.robot.bounds, self.known_cache)
        return float(kept - new)

    def _plan_on_ahead(self, view: ScanView, goal: np.ndarray, visited: np.ndarray,
                       plan: LocalPlan, excluded) -> tuple[LocalPlan, float] | None:
        """
        Return a plan on ahead where ``plan``, on reaching q_p, turns back by a small saving.

        The segment just driven ran from where it was planned to q_p. A detour (not to the goal
        nor along the line of sight) whose q_p lies more than :data:`HORIZON_SWITCH_RAD` off that
        direction switches to another way, as on the horizon: q_p is chosen again among the
        frontier positions ahead (within 90 degrees), and taken unless the one behind saves more
        than the margin of eq. 5 (:meth:`horizon_saving`). Returns that plan and what
        the one behind saves [m]; None: ``plan`` stands.
        """
        xy = view.robot_xy
        if not self.projected or not self.visited or plan.projected.method in (
                ProjectionMethod.GOAL, ProjectionMethod.LINE_OF_SIGHT):
            return None
        driven = self.projected[-1] - self.visited[-1]
        if turn_between(xy, xy + driven, plan.projected.xy) <= HORIZON_SWITCH_RAD:
            return None
        problem = view.problem
        projected, projection_ms = project_on_problem(
            problem, goal, visited, self.planner, excluded, view.known_hits, self.robot.bounds,
            self.known_cache, ahead=driven)
        if projected is None or not np.all(np.isfinite(projected.xy)):
            return None
        saves_m = self.horizon_saving(view, goal, visited, plan, projected.xy)
        if saves_m > self.switch_margin_m:
            return None
        ahead = plan_to(problem, projected, self.planner, projection_ms=projection_ms)
        return (ahead, saves_m) if ahead.status is PlanStatus.SEGMENT else None

    def _plan_closer(self, view: ScanView, goal: np.ndarray,
                     visited: np.ndarray) -> LocalPlan | None:
        """
        Return a plan closer to the known way on where the scan has no way on; None: none.

        The last resort before the goal is given up as unreachable
        (:func:`ehpf_ros.planning.projection.approach_without_frontier`).
        """
        started = time.perf_counter()
        projected = approach_without_frontier(view.problem, goal, visited, self.planner.ga,
                                              view.known_hits, self.robot.bounds,
                                              self.known_cache)
        if projected is None:
            return None
        plan = plan_to(view.problem, projected, self.planner,
                       projection_ms=(time.perf_counter() - started) * 1e3)
        return plan if plan.status is PlanStatus.SEGMENT else None

    def _plan_narrow(self, view: ScanView, goal: np.ndarray, visited: np.ndarray,
                     plan: LocalPlan) -> LocalPlan | None:
        """
        Plan the scan again at the hard margin; None where its q_p would not replace ``plan``'s.

        Most detours keep the wall margin, so the choice is screened first by the exhaustive
        one (the least eq. 5 / eq. 6 among the beams' positions, no GA: a few milliseconds
        where the GAs take ten or more); the GAs run, and the field is solved, only where that
        q_p would replace the plan's.
        """
        wide_open = view.problem_with_margin(self.hard_margin_m, partial_cells=True)
        config = replace(self.planner, wall_margin_m=self.hard_margin_m)
        excluded = arcs_near(wide_open, np.array(self.dead_ends), STUCK_RADIUS_M)

        def beats(choice_config):
            projected, projection_ms = project_on_problem(
                wide_open, goal, visited, choice_config, excluded, view.known_hits,
                self.robot.bounds, self.known_cache)
            if projected is None or not np.all(np.isfinite(projected.xy)) \
                    or not narrow_beats(plan, projected):
                return None
            return projected, projection_ms

        if beats(replace(config, ga=replace(config.ga, exhaustive=True))) is None:
            return None
        chosen = beats(config)
        if chosen is None:
            return None
        plan = plan_to(wide_open, chosen[0], config, projection_ms=chosen[1])
        if plan.status is not PlanStatus.SEGMENT:
            return plan
        # Its cells may be only partly clear: the segment is kept off the returns in them.
        return replace(plan, segment=centred_in_gaps(
            plan.segment, wide_open.hits, wide_open.clearance_m, self.planner.resolution_m / 2))


def turn_between(xy, a, b) -> float:
    """Return the angle [rad] between the directions from ``xy`` to ``a`` and to ``b``."""
    (ax, ay), (bx, by) = np.subtract(a, xy), np.subtract(b, xy)
    return abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by))


def narrow_beats(plan: LocalPlan, narrow: ProjectedPoint) -> bool:
    """
    Return whether a q_p at the hard margin is taken over ``plan`` at the wall margin.

    Where the plan has no way on, where the q_p saves more than :data:`NARROW_GAIN_M` of eq. 6,
    or where the plan only gets closer to a passage (APPROACH) and the q_p reaches a frontier
    or the goal at no greater cost; and only if its field then gives a segment.
    """
    return (plan.status is not PlanStatus.SEGMENT
            or narrow.fitness < plan.projected.fitness - NARROW_GAIN_M
            or (plan.projected.method is ProjectionMethod.APPROACH
                and narrow.method is not ProjectionMethod.APPROACH
                and narrow.fitness <= plan.projected.fitness))
