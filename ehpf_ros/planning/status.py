"""
The planner's state, as the planner reports it and the optimiser and the experiment read it.

On the wire it is one ``diagnostic_msgs/DiagnosticStatus`` in a ``DiagnosticArray`` on
``ehpf/status`` (:mod:`ehpf_ros.nodes.conversions`); here it is a plain dataclass.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

STATUS_NAME = 'ehpf_ros: planner'  # DiagnosticStatus.name of the planner's status


class PlannerState(enum.Enum):
    """What the planner is doing; the value is what the status message carries."""

    WAITING = 'waiting'  # for odometry, a scan or a goal
    PLANNING = 'planning'  # posing and solving a local field
    DRIVING = 'driving'  # tracking the current segment
    GOAL_REACHED = 'goal_reached'  # the attempt ended at the goal
    STUCK = 'stuck'  # no progress; trying another frontier
    UNREACHABLE = 'unreachable'  # no frontier left: the robot stopped, the attempt failed
    WAITING_FOR_ROUTE = 'waiting_for_route'  # between attempts, for the evolved path
    FINISHED = 'finished'  # every attempt is done
    INVALID_INPUT = 'invalid_input'  # a scan, odometry or goal was refused

    @property
    def ends_attempt(self) -> bool:
        """Whether this state closes an attempt (the optimiser evolves after it)."""
        return self in (PlannerState.GOAL_REACHED, PlannerState.UNREACHABLE)

    @property
    def level(self) -> int:
        """Return the diagnostic level: 0 OK, 1 WARN, 2 ERROR."""
        if self in (PlannerState.UNREACHABLE,):
            return 2
        if self in (PlannerState.STUCK, PlannerState.INVALID_INPUT):
            return 1
        return 0


@dataclass(frozen=True)
class PlannerStatus:
    """One status report: state, attempt number and the figures of the attempt so far."""

    state: PlannerState
    attempt: int  # 1-based
    stamp_s: float  # simulated time of the report [s]
    message: str = ''
    distance_to_goal_m: float = float('nan')
    local_fields: int = 0  # local fields solved in this attempt
    path_length_m: float = 0.0  # driven so far in this attempt
    attempts: int = 1  # attempts planned in all
    route_kind: str = ''  # of the route followed: 'proven', 'bet', or '' while exploring
    bets: int = 0  # routes through unseen space taken up in this attempt
    bets_abandoned: int = 0  # of those, given up for the known way (over their budget)
    routes_refused: int = 0  # evolved routes that failed the planner's clearance check
    # The shortest attempt that reached the goal so far, this one included [m] (inf: none).
    best_length_m: float = float('inf')
    abandoned_at: tuple[tuple[float, float], ...] = ()  # where bets were given up (x, y) [m]
    # Where the attempt stopped for a return in its way, and where it replanned its route
    # (blocked, stuck or over budget), (x, y) [m].
    waited_at: tuple[tuple[float, float], ...] = ()
    replanned_at: tuple[tuple[float, float], ...] = ()


STATUS_PERIOD_S = 1.0  # [s] simulated time between two status reports at the latest


class StatusThrottle:
    """Decides when a status is published: on a change of state or message, else once a period."""

    def __init__(self, period_s: float = STATUS_PERIOD_S):
        self.period_s = period_s
        self._published: tuple[PlannerState, str] | None = None
        self._stamp_s = -math.inf

    def due(self, state: PlannerState, message: str, stamp_s: float, force: bool = False) -> bool:
        """Whether to publish the status now; if so, it counts as published."""
        now = (state, message)
        if force or now != self._published or stamp_s - self._stamp_s >= self.period_s:
            self._published = now
            self._stamp_s = stamp_s
            return True
        return False
