"""
The usual way instead of EHPF's first attempt: optimistic replanning on the attempt's own map.

A robot that sees only what its sensor shows is most often driven under the free-space
assumption of "Fast Replanning for Navigation in Unknown Terrain" (S. Koenig and M. Likhachev,
the D* Lite paper): plan the shortest path to the goal on the map built so far, taking every
unknown cell as free, drive it, and plan again when the scans show that the world is not as
assumed. D* Lite repairs the previous search incrementally; here the search is simply run
again, which gives the same path. :class:`OptimisticReplanner` does this with the parts the
navigator uses, so that a comparison measures the planning and nothing else:

- the map is a :class:`ehpf_ros.learning.sensed_map.SensedMap` built from every scan of the
  attempt;
- the path is the cheapest 8-connected cell path (:func:`ehpf_ros.learning.routes.grid_route`,
  Dijkstra) priced by the clearance model every route the navigator plans itself is planned
  on (:func:`ehpf_ros.learning.known_way.route_model`: cells nearer to a return than the robot
  radius plus the hard margin of :mod:`ehpf_ros.learning.clearance` and half a cell diagonal for
  the tracking forbidden, cells within the preferred route margin priced extra), except that an
  unknown cell costs what a free one does; the cell path is then pulled straight along lines of
  sight
  (:func:`ehpf_ros.learning.routes.shortcut`);
- where the tracking allowance closes every way (a gap wider than the hard margin on both
  sides allows, but narrower than with the allowance), the path is planned at the hard margin
  alone, the narrowest EHPF's narrow ways take too, so that both keep the same clearance floor,
  and planned again on every scan until the allowance is back;
- it is tracked by the navigator's pure pursuit with the look-ahead it uses along routes,
  turning on the spot first where a new path starts far off the heading, as the navigator
  does.

When to plan again. Every scan, in effect: the path is planned again exactly when a scan has
added an occupied cell that blocks the rest of the path or makes it dearer. As unknown cells
already cost what free ones do and evidence never removes an obstacle, prices only ever rise,
so a remaining path whose price has not risen is still the cheapest from where the robot
stands, and planning again would return it (up to the tracking offset). Scans that add no
occupied cell are not even checked; this keeps a plan (tens of milliseconds) off most scans.

The attempt ends with GOAL_REACHED within the navigator's goal tolerance, and with
UNREACHABLE when no cell path is left for the disk even through unknown space.

Poses are (x [m], y [m], yaw [rad]) in the odom (= world) frame; times are simulated seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field as dataclass_field, replace

import numpy as np

from ehpf_ros.learning.clearance import CHECK_MARGIN_M, Clearance, HARD_MARGIN_M, ROUTE_MARGIN_M
from ehpf_ros.learning.known_way import tracking_allowance_m
from ehpf_ros.learning.routes import EvolutionSettings, grid_route, Mode, RouteCostModel, shortcut
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.control import ControllerConfig, lookahead_point, track
from ehpf_ros.planning.driving import ROUTE_LOOKAHEAD_M
from ehpf_ros.planning.local_planner import RESOLUTION_M
from ehpf_ros.planning.looking import TURN_TOLERANCE_RAD
from ehpf_ros.planning.navigator import GOAL_TOLERANCE_M, ROUTE_ALIGN_RAD, Step
from ehpf_ros.planning.progress import DrivenPath
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import path_length, wrap_angle
from ehpf_ros.world.scan import check_scan, clean_ranges, hit_points, ScanError

PRICE_SLACK = 1e-9  # relative rise of the remaining path's price that is only float rounding


def route_controller() -> ControllerConfig:
    """Return the controller the navigator drives routes with (its shorter look-ahead)."""
    config = ControllerConfig()
    return replace(config, lookahead_m=min(config.lookahead_m, ROUTE_LOOKAHEAD_M))


@dataclass(frozen=True)
class BaselineConfig:
    """Parameters of the optimistic replanner; the defaults are the navigator's own."""

    resolution_m: float = RESOLUTION_M  # [m] cell size of the map, the navigator's
    hard_margin_m: float = HARD_MARGIN_M  # [m] no path comes closer beyond the radius
    route_margin_m: float = ROUTE_MARGIN_M  # [m] a path prefers this clearance (closer costs)
    goal_tolerance_m: float = GOAL_TOLERANCE_M  # [m] the goal counts as reached this close
    align_rad: float = ROUTE_ALIGN_RAD  # [rad] a new path this far off the heading: turn first
    controller: ControllerConfig = dataclass_field(default_factory=route_controller)


def optimistic_model(sensed: SensedMap, clearance: Clearance, start_xy, goal_xy,
                     tracking: bool = True) -> RouteCostModel:
    """
    Return the navigator's route cost model with unknown cells priced as free ones.

    The margins are those of :func:`ehpf_ros.learning.known_way.route_model`, the tracking
    allowance beyond the hard margin included unless ``tracking`` is False (a tight plan,
    through a gap that leaves no room for it).
    """
    hard = clearance.hard_margin_m + (tracking_allowance_m(sensed) if tracking else 0.0)
    settings = EvolutionSettings(margin_m=max(clearance.route_margin_m, hard),
                                 hard_margin_m=hard, unknown_cost_per_m=0.0)
    return RouteCostModel(sensed, clearance.radius_m, hard, Mode.EXPLORE, settings,
                          endpoints=(np.asarray(start_xy, float), np.asarray(goal_xy, float)),
                          margin_m=settings.margin_m)


def optimistic_path(sensed: SensedMap, clearance: Clearance, start_xy, goal_xy,
                    tracking: bool = True) -> tuple[np.ndarray | None, RouteCostModel]:
    """Return the cheapest path with unknown cells taken as free (None: none), and its model."""
    model = optimistic_model(sensed, clearance, start_xy, goal_xy, tracking)
    cells = grid_route(model, np.asarray(start_xy, float), np.asarray(goal_xy, float))
    return (None if cells is None else shortcut(cells, model)), model


class OptimisticReplanner:
    """
    The usual first attempt, one scan at a time (see the module docstring).

    :meth:`step` has the contract of :meth:`ehpf_ros.planning.navigator.Navigator.step`: one scan
    and the pose of its instant in, a :class:`ehpf_ros.planning.navigator.Step` out whose
    ``command`` is the twist and whose ``attempt_ended`` says the attempt is over; :attr:`state`
    and
    :attr:`message` say how. So one drive loop runs either.
    """

    def __init__(self, robot: RobotModel, config: BaselineConfig = BaselineConfig()):
        self.robot = robot
        self.config = config
        self.goal = np.asarray(robot.goal, dtype=float)
        self.sensed = SensedMap.covering(robot.bounds, config.resolution_m)
        self.clearance = Clearance(robot.radius_m, hard_margin_m=config.hard_margin_m,
                                   route_margin_m=config.route_margin_m,
                                   check_margin_m=min(CHECK_MARGIN_M, config.hard_margin_m))
        self.state = PlannerState.WAITING
        self.message = 'waiting for the first scan'
        self.path = DrivenPath()  # positions at the accepted scans
        self.plan: np.ndarray | None = None  # (M, 2) the path being driven
        self.plans = 0  # paths planned in this attempt (the first one included)
        self.tight_plans = 0  # of those, planned without the tracking allowance
        self.progress = 0  # index of the plan's vertex the robot has passed
        self.turn_to: float | None = None  # [rad] heading to turn to before driving on
        self.last_stamp_s: float | None = None
        self._model: RouteCostModel | None = None  # the prices the plan was made with
        self._tracking = True  # whether it keeps the tracking allowance beyond the hard margin
        self._occupied = 0  # occupied cells of the map when the plan was last judged

    # --- what the attempt did -----------------------------------------------------------

    @property
    def ended(self) -> bool:
        """Whether the attempt is over (GOAL_REACHED or UNREACHABLE)."""
        return self.state.ends_attempt

    # --- one scan -----------------------------------------------------------------------

    def step(self, stamp_s: float, pose, angles_body, ranges, range_min_m: float = 0.0,
             noise_std_m: float = 0.0) -> Step:
        """
        Answer one scan taken at ``pose`` at simulated time ``stamp_s`` with one command.

        ``noise_std_m`` [m] is the scan's range noise, as the navigator's.

        A scan not newer than the last one, a non-finite pose, a malformed scan or one without
        a valid beam is refused with INVALID_INPUT and a zero command, never raising.
        """
        stamp_s = float(stamp_s)
        if self.last_stamp_s is not None and not stamp_s > self.last_stamp_s:
            return self._refuse(f'scan stamped {stamp_s:.3f} s is not newer than the last one')
        try:
            pose = tuple(float(v) for v in pose)
        except (TypeError, ValueError):
            pose = (math.nan,) * 3
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            return self._refuse(f'pose {pose} at {stamp_s:.3f} s is not finite')
        try:
            angles_body, ranges = check_scan(angles_body, ranges)
        except ScanError as error:
            return self._refuse(f'scan at {stamp_s:.3f} s refused: {error}')
        cleaned = clean_ranges(ranges, range_min_m, self.robot.sensor.range_m)
        if np.isnan(cleaned).all():
            return self._refuse(f'scan at {stamp_s:.3f} s has no valid beam')
        self.last_stamp_s = stamp_s
        angles_world = angles_body + pose[2]
        xy = np.array(pose[:2])
        self.sensed.add_scan(xy, angles_world, cleaned, self.robot.sensor.range_m, stamp_s,
                             noise_std_m)
        step = Step(accepted=True)
        if self.ended:
            return step
        self.path.add(xy)
        if np.linalg.norm(self.goal - xy) <= self.config.goal_tolerance_m:
            return self._end(step, PlannerState.GOAL_REACHED,
                             f'goal reached: {self.path.length_m:.2f} m, {self.plans} paths')
        why = self._replan_reason(xy)
        if why is not None:
            if not self._plan(xy):
                return self._end(step, PlannerState.UNREACHABLE,
                                 f'{why}: no path to the goal even through unknown space from '
                                 f'({xy[0]:.2f}, {xy[1]:.2f}): unreachable, stopped')
            step.segment = self.plan
            step.logs.append(('debug', f'{why}: path {self.plans}, '
                              f'{path_length(self.plan):.2f} m'
                              + (', at the hard margin alone' if self.tight else '')))
            self._set_turn(pose)
        if self.turn_to is not None:
            error = wrap_angle(self.turn_to - pose[2])
            if abs(error) > TURN_TOLERANCE_RAD:
                step.command = (0.0, math.copysign(self.config.controller.max_angular_radps,
                                                   error))
                self.state, self.message = PlannerState.PLANNING, 'turning to the new path'
                return step
            self.turn_to = None
        hits = hit_points(xy, angles_world, cleaned)
        clearance = (float(np.min(np.linalg.norm(hits - xy, axis=1))) - self.robot.radius_m
                     if len(hits) else math.inf)
        command = track(pose, self.plan, self.progress, clearance, self.config.controller)
        self.progress = command.progress
        step.command = (command.linear_mps, command.angular_radps)
        self.state = PlannerState.DRIVING
        self.message = f'driving path {self.plans} ({command.remaining_m:.2f} m left)'
        return step

    # --- helpers ------------------------------------------------------------------------

    @property
    def tight(self) -> bool:
        """Whether the path being driven was planned without the tracking allowance."""
        return not self._tracking

    def _plan(self, xy: np.ndarray) -> bool:
        """
        Plan the path from ``xy``: with the tracking allowance, else without; False if neither.

        A gap narrower than the allowance and the hard margin on both sides is closed to the
        first plan; the goal is unreachable only when the hard margin alone closes it, even
        through unknown space.
        """
        for tracking in (True, False):
            plan, model = optimistic_path(self.sensed, self.clearance, xy, self.goal, tracking)
            if plan is not None:
                self.plan, self._model, self._tracking = plan, model, tracking
                self.progress = 0
                self.plans += 1
                self.tight_plans += self.tight
                self._occupied = int(np.count_nonzero(self.sensed.occupied))
                return True
        return False

    def _replan_reason(self, xy: np.ndarray) -> str | None:
        """Return why the path must be planned again now, or None (module docstring)."""
        if self.plan is None:
            return 'first scan'
        if self.tight:
            return 'the path keeps no tracking allowance: trying with it again'
        occupied = int(np.count_nonzero(self.sensed.occupied))
        if occupied == self._occupied:
            return None
        self._occupied = occupied
        rest = np.vstack([xy, self.plan[self.progress + 1:]])
        model = optimistic_model(self.sensed, self.clearance, xy, self.goal, self._tracking)
        price, feasible = model.segment_cost(rest[:-1], rest[1:])
        if not feasible.all():
            return 'a newly seen obstacle blocks the path'
        before, _ = self._model.segment_cost(rest[:-1], rest[1:])
        if price.sum() > before.sum() * (1.0 + PRICE_SLACK):
            return 'a newly seen obstacle makes the path dearer'
        return None

    def _set_turn(self, pose):
        """Turn on the spot first where the new path starts more than ``align_rad`` off."""
        ahead = lookahead_point(self.plan, 0, self.plan[0], self.config.controller.lookahead_m)
        offset = ahead - np.asarray(pose[:2], dtype=float)
        bearing = math.atan2(offset[1], offset[0])
        if np.hypot(*offset) > 1e-9 and abs(wrap_angle(bearing - pose[2])) > self.config.align_rad:
            self.turn_to = bearing
        else:
            self.turn_to = None

    def _end(self, step: Step, state: PlannerState, message: str) -> Step:
        self.state, self.message = state, message
        self.plan, self.turn_to = None, None
        step.command = (0.0, 0.0)
        step.attempt_ended = True
        step.logs.append(('info' if state is PlannerState.GOAL_REACHED else 'error', message))
        return step

    def _refuse(self, reason: str) -> Step:
        if not self.ended:
            self.state, self.message = PlannerState.INVALID_INPUT, reason
        return Step(logs=[('warn', reason + '; stopping')])
