"""
Driving one attempt, scan by scan: exploring with local fields, following a route, turning.

The :class:`Driver` of a :class:`ehpf_ros.planning.navigator.Navigator` answers each accepted
scan of a running attempt with one command. It owns the motion: the segment being driven
(:class:`ehpf_ros.planning.progress.SegmentTracker`) and a turn on the spot in progress. The
attempt (goal, route follower, explorer, driven path) and its status are the navigator's: the
driver reads them, says what it does through :meth:`Navigator.set_state`, and ends the attempt
itself.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ehpf_ros.planning.checks import goal_enclosed
from ehpf_ros.planning.control import ControllerConfig
from ehpf_ros.planning.exploring import HORIZON_DRIVEN, NO_SEGMENT, Outcome, Q_P_REACHED
from ehpf_ros.planning.looking import alignment_bearing, facing, turn_command
from ehpf_ros.planning.progress import SegmentTracker
from ehpf_ros.planning.scan_view import ScanView
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import wrap_angle

if TYPE_CHECKING:
    from ehpf_ros.planning.navigator import Navigator, Step

ROUTE_LOOKAHEAD_M = 0.15  # [m] pure pursuit look-ahead along a route (at most the controller's)
# [rad] a way on within this of the edge of a narrow field of view counts as unseen: the beams
# there show its first metres only, not the walls beside it (20 degrees)
LOOK_INSET_RAD = math.radians(20.0)
# Returns of a scan within the robot radius of the goal that make it unreachable: a wall or a
# body there gives several, a spurious return (dust, a glint) one
GOAL_BLOCKED_RETURNS = 2


def motion_pose(pose, now_pose=None) -> np.ndarray:
    """
    Return the pose (x [m], y [m], yaw [rad]) a command is for: ``now_pose``, else ``pose``.

    ``now_pose`` is the robot's newest pose, from odometry newer than the scan ``pose`` was
    taken at; one that is None, not three numbers or not finite gives way to ``pose``.
    """
    pose = np.asarray(pose, dtype=float)
    if now_pose is None:
        return pose
    now = np.asarray(now_pose, dtype=float).reshape(-1)
    return now if now.shape == (3,) and np.all(np.isfinite(now)) else pose


class Driver:
    """The motion of one attempt of a navigator (see the module docstring)."""

    def __init__(self, nav: Navigator):
        self.nav = nav
        self.tracker = SegmentTracker()
        self.turn_to: float | None = None  # [rad] the heading a turn on the spot is for
        self.looked_first = False  # the look before the attempt's first plan was made
        controller = nav.config.controller
        self._route_controller = replace(controller, lookahead_m=min(
            controller.lookahead_m, ROUTE_LOOKAHEAD_M))

    def stop(self):
        """Drop the segment and any turn: a new goal was set."""
        self.tracker.drop()
        self.turn_to = None

    def driving_text(self) -> str:
        """Return the DRIVING message: where the segment goes, and the local field count."""
        target = self.tracker.segment[-1]
        kind = 'the goal' if self.tracker.to_goal else 'q_p'
        return (f'driving to {kind} ({target[0]:.2f}, {target[1]:.2f}), local field '
                f'{self.nav.local_fields}')

    def drive(self, step: Step, stamp_s: float, pose, view: ScanView, command_pose):
        """
        Answer one accepted scan of a running attempt with a command, planning as needed.

        Where to go is decided at the scan's ``pose``; the command (tracking, turning) is for
        the robot at ``command_pose``, its newest pose (:func:`motion_pose`).
        """
        nav, goal = self.nav, self.nav.goal
        xy = np.array(pose[:2])
        distance = float(np.linalg.norm(goal - xy))
        if distance <= nav.config.goal_tolerance_m:
            self._end(step, stamp_s, PlannerState.GOAL_REACHED,
                      f'goal reached in attempt {nav.attempt}: {nav.path.length_m:.2f} m, '
                      f'{nav.local_fields} local fields')
            return
        if distance <= nav.robot.sensor.range_m and len(view.hits):
            to_wall = float(view.hit_distance(goal)[0])
            inside = np.count_nonzero(np.hypot(*(view.hits - goal).T) < nav.robot.radius_m)
            if inside >= GOAL_BLOCKED_RETURNS:
                self._end(step, stamp_s, PlannerState.UNREACHABLE,
                          f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies {to_wall:.2f} m '
                          'from a sensed wall, inside the robot radius: unreachable, stopped')
                return
        if self.turn_to is not None and self._turning(step, stamp_s, command_pose):
            return
        if nav.follower.pending:
            step.logs.extend(nav.follower.begin(xy, nav.path.points))
        if nav.follower.active:
            self._drive_route(step, stamp_s, pose, view, command_pose)
            if nav.follower.active:
                return
        why = nav.explorer.replan_reason(
            self.tracker, stamp_s, xy, view, goal, nav.config.waypoint_tolerance_m,
            nav.config.replan_in_view, nav.config.progress_timeout_s,
            nav.config.replan_dearer_m, nav.config.replan_horizon * nav.robot.sensor.range_m)
        if why == 'stuck':
            self._say_stuck()
            nav.report(step, stamp_s)
        if why == Q_P_REACHED and self._look_along_the_way_on(step, command_pose, view):
            return
        if why == NO_SEGMENT and self._look_before_the_first_plan(step, pose, command_pose, view):
            return
        if why is not None:
            if goal_enclosed(nav.sensed, xy, goal, nav.robot.radius_m,
                             nav.robot.wall_thickness_m, nav.noise_m):
                self._unreachable(step, stamp_s, xy,
                                  f'goal ({goal[0]:.2f}, {goal[1]:.2f}) is enclosed by sensed '
                                  'walls: no way through known or unknown space from '
                                  f'({xy[0]:.2f}, {xy[1]:.2f}): unreachable, stopped')
                return
            if not self._plan(step, stamp_s, pose, view, why):
                return
            if self._align_with_segment(step, command_pose):
                return
        # A narrow way leaves the robot a few centimetres: tracked as tightly as a route.
        self._track(step, command_pose, view, self._route_controller if self.tracker.narrow
                    else nav.config.controller)

    def _track(self, step: Step, pose, view: ScanView, controller: ControllerConfig):
        """Command pure pursuit along the segment; say DRIVING."""
        command = self.tracker.track(pose, view.clearance(), controller)
        step.command = (command.linear_mps, command.angular_radps)
        if self.nav.state is not PlannerState.DRIVING:
            self.nav.set_state(PlannerState.DRIVING, self.driving_text())

    def _turning(self, step: Step, stamp_s: float, pose) -> bool:
        """Go on turning on the spot towards ``turn_to``; False once facing it."""
        if not facing(self.turn_to, pose[2]):
            step.command = turn_command(self.turn_to, pose[2],
                                        self.nav.config.controller.max_angular_radps)
            if self.nav.state is PlannerState.INVALID_INPUT:  # good input again: say so
                if self.tracker.segment is None:
                    self.nav.set_state(PlannerState.PLANNING, 'turning to look')
                else:
                    self.nav.set_state(PlannerState.DRIVING, self.driving_text())
            return True
        self.turn_to = None
        if self.tracker.segment is not None:  # aligned with a new segment: its time starts now
            self.tracker.progress_stamp_s = stamp_s
        return False

    def _drive_route(self, step: Step, stamp_s: float, pose, view: ScanView, command_pose):
        """Drive the route stretch by stretch; replan it where blocked, stuck or too long."""
        nav, follower, tracker = self.nav, self.nav.follower, self.tracker
        xy = np.array(pose[:2])
        way = follower.budget_exceeded(xy, nav.path.length_m, nav.path.points, stamp_s)
        if way is not None:
            step.logs.extend(follower.abandon(xy, way))
            tracker.drop()
        elif follower.blocked(view, xy):
            step.logs.extend(follower.replan(xy, nav.path.length_m, nav.path.points,
                                             'a newly seen wall blocks the route ahead'))
            tracker.drop()
        elif tracker.segment is not None and tracker.stalled(
                stamp_s, xy, nav.config.progress_timeout_s):
            self._say_stuck()
            nav.report(step, stamp_s)
            step.logs.extend(follower.replan(xy, nav.path.length_m, nav.path.points,
                                             'no progress along the route'))
            tracker.drop()
        if not follower.active:
            return
        if tracker.segment is not None and follower.reached(xy):
            tracker.drop()
        if tracker.segment is None:
            tracker.start(follower.stretch(xy), stamp_s, to_goal=False)
            step.segment = tracker.segment
            nav.set_state(PlannerState.DRIVING, self.driving_text())
            if self._align_with_segment(step, command_pose):
                return
        # Pure pursuit cuts inside a curve by up to about the look-ahead: along a driven path,
        # which passed walls closely, a shorter one keeps to it.
        self._track(step, command_pose, view, self._route_controller)

    def _say_stuck(self):
        end = self.tracker.segment[-1]
        self.nav.set_state(PlannerState.STUCK,
                           f'no progress for {self.nav.config.progress_timeout_s:g} s towards '
                           f'({end[0]:.2f}, {end[1]:.2f}): trying another '
                           + ('way' if self.nav.follower.active else 'frontier'))

    def _align_with_segment(self, step: Step, pose) -> bool:
        """Turn on the spot towards a new segment far off the heading; True if so (looking)."""
        config = self.nav.config
        align = config.align_rad if self.nav.route is None else config.route_align_rad
        bearing = alignment_bearing(self.tracker.segment, pose, align,
                                    config.controller.lookahead_m)
        if bearing is None:
            return False
        self._turn_towards(step, bearing, pose)
        return True

    def _look_along_the_way_on(self, step: Step, pose, view: ScanView) -> bool:
        """
        At q_p, turn a narrow sensor towards the way on round what is known; True if turning.

        The next scan then looks where the known geometry says the way goes, not back the way
        the last stretch of the segment happened to come. Not while following a route, whose
        via points say where to go.
        """
        if self.nav.route is not None:
            return False
        yaw = self.nav.explorer.way_on_yaw(view, self.nav.goal, self.tracker.segment)
        if yaw is None or facing(yaw, pose[2]):
            return False
        self.tracker.drop()
        self.nav.set_state(PlannerState.PLANNING, 'q_p reached: turning to look along the way on')
        self._turn_towards(step, yaw, pose)
        return True

    def _look_before_the_first_plan(self, step: Step, pose, command_pose, view: ScanView) -> bool:
        """
        Before the attempt's first plan, turn a narrow sensor towards the way on; True if turning.

        A robot set down facing away from the goal sees nothing behind it, and its first plan,
        on that scan alone, would head off the way it happens to face. Where the way on round
        what the first scan shows (:meth:`Explorer.way_on_yaw`) lies outside the field of
        view, or within :data:`LOOK_INSET_RAD` of its edge, it turns to that way first and
        plans on the scan that sees it. Once per attempt; not while following a route, whose
        via points say where to go.
        """
        nav = self.nav
        if self.looked_first or nav.route is not None or nav.explorer.local_fields:
            return False
        self.looked_first = True
        yaw = nav.explorer.way_on_yaw(view, nav.goal, np.array([pose[:2]]))
        if yaw is None or abs(wrap_angle(yaw - pose[2])) \
                <= nav.robot.sensor.fov_rad / 2.0 - LOOK_INSET_RAD:
            return False
        nav.set_state(PlannerState.PLANNING, 'turning to look along the way on before the '
                      'first plan')
        self._turn_towards(step, yaw, command_pose)
        return True

    def _turn_towards(self, step: Step, yaw: float, pose):
        """Begin a turn on the spot to ``yaw`` [rad]: :meth:`_turning` goes on with it."""
        self.turn_to = yaw
        step.command = turn_command(yaw, pose[2], self.nav.config.controller.max_angular_radps)

    def _plan(self, step: Step, stamp_s: float, pose, view: ScanView, why: str) -> bool:
        """Solve a local field for a new segment (the explorer's); False if the robot stands."""
        nav = self.nav
        xy = np.array(pose[:2])
        decision = nav.explorer.plan(view, pose, nav.goal, why, horizon=why == HORIZON_DRIVEN,
                                     reached=why == Q_P_REACHED)
        step.plans.extend(decision.plans)
        step.logs.extend(decision.logs)
        step.times = decision.plan.times
        if decision.outcome is Outcome.KEEP:
            self.tracker.renew_horizon(xy)
            return True
        if decision.outcome is Outcome.TURN:
            self.turn_to = decision.turn_to
            self.tracker.drop()
            nav.set_state(PlannerState.PLANNING, 'no free frontier in view: turning to look')
            step.command = (0.0, math.copysign(nav.config.controller.max_angular_radps, 1.0))
            return False
        if decision.outcome is Outcome.UNREACHABLE:
            self._unreachable(step, stamp_s, xy, decision.message)
            return False
        narrow = decision.plan.problem.clearance_m < nav.clearance.radius_m + \
            nav.config.planner.wall_margin_m - 1e-9
        self.tracker.start(decision.plan.segment, stamp_s, to_goal=decision.to_goal,
                           narrow=narrow)
        step.segment = decision.plan.segment
        nav.set_state(PlannerState.DRIVING, self.driving_text())
        return True

    def _end(self, step: Step, stamp_s: float, state: PlannerState, message: str):
        """End the attempt: stop, say so; after the last attempt's goal, FINISHED too."""
        step.command = (0.0, 0.0)
        step.attempt_ended = True
        self.tracker.drop()
        self.nav.set_state(state, message)
        step.logs.append(('info' if state is PlannerState.GOAL_REACHED else 'error', message))
        if state is PlannerState.GOAL_REACHED:
            self.nav.proven.add(self.nav.path.points)
        if state is PlannerState.GOAL_REACHED and not self.nav.more_attempts:
            self.nav.report(step, stamp_s, force=True)
            self.nav.set_state(PlannerState.FINISHED,
                               f'all {self.nav.config.attempts} attempts done: {message}')

    def _unreachable(self, step: Step, stamp_s: float, xy, message: str):
        """End the attempt UNREACHABLE, unless a proven path shows a way: then take that."""
        if self.nav.proven:
            step.logs.extend(self.nav.follower.replan(
                xy, self.nav.path.length_m, self.nav.path.points,
                'exploring found no way on, but an earlier attempt reached the goal'))
            if self.nav.follower.active:
                self.tracker.drop()
                return
        self._end(step, stamp_s, PlannerState.UNREACHABLE, message)
