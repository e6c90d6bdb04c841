"""
The planner's handover between attempts: the scan held back, the reset and route awaited.

Attempt k ends at the goal: the goal scan is held unanswered while the world is reset (so that a
lockstep simulator holds its time), then the node waits for the evolved route stamped with the
instant the goal was reached, holding the next scan in lockstep. Every wait is bounded by a wall
deadline. It knows nothing of ROS: stamps are plain seconds, scans whatever the caller passes.
"""

from __future__ import annotations

import enum
import math

# [s] stamps this close are one instant: seconds as float64 round a stamp by a nanosecond.
SAME_INSTANT_S = 1e-6


class Phase(enum.Enum):
    """Where the node is in the attempt cycle (the navigator holds the planning state)."""

    RUNNING = 'running'  # scans are answered by the navigator
    RESETTING = 'resetting'  # the goal scan is held until the reset service answers
    WAITING_FOR_ROUTE = 'waiting_for_route'  # scans held (lockstep) or answered with zero


class Handover:
    """The attempt cycle's phase, the scan held, the attempt end awaiting its route, the wait."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s  # [s] wall time each wait takes at most
        self.phase = Phase.RUNNING
        self.held = None  # (scan, arrival wall [s]) unanswered between attempts (lockstep)
        self.goal_stamp_s = 0.0  # [s] the attempt end whose route is awaited
        self.deadline_s = math.inf  # wall [s] that bounds the current wait
        self.route = None  # (points (M, 2), stamp [s]) of the last evolved path

    def start_reset(self, scan, arrival: float, stamp: float, now: float):
        """Hold the goal scan of the attempt that ended at ``stamp``; wait for the reset."""
        self.held = (scan, arrival)
        self.phase = Phase.RESETTING
        self.goal_stamp_s = stamp
        self.deadline_s = now + self.timeout_s

    def wait_for_route(self, now: float):
        """Wait for the route; return the held goal scan, to be answered now (None if none)."""
        held, self.held = self.held, None
        self.phase = Phase.WAITING_FOR_ROUTE
        self.deadline_s = now + self.timeout_s
        return held

    def route_answers(self) -> bool:
        """Tell whether the last route is stamped with the attempt end it must answer."""
        return abs(self.route[1] - self.goal_stamp_s) <= SAME_INSTANT_S

    def begin(self):
        """Run the next attempt; return the scan held, to be answered now (None if none)."""
        self.phase = Phase.RUNNING
        self.deadline_s = math.inf
        held, self.held = self.held, None
        return held

    def expired(self, now: float) -> Phase | None:
        """Return the phase whose wait has run out at ``now``; None while time remains."""
        return None if now < self.deadline_s else self.phase
