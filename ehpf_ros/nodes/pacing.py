"""
The simulator's pacing: how far simulated time may go now, on the wall clock and in lockstep.

Wall time elapsed, times ``real_time_factor``, is credit of simulated time, capped after a stall
so that the simulation catches up on at most ``MAX_LAG_WALL_S`` of wall time (and never on less
than a scan period). In lockstep a scan that went out holds time until its answer (a
``cmd_vel``) comes or the timeout runs out; an answer to a scan taken before a reset is
discarded, so that the new attempt starts at rest. It knows nothing of ROS: times are plain
seconds of the caller's monotonic clock.
"""

from __future__ import annotations

import enum

MAX_LAG_WALL_S = 0.25  # [s] wall time of simulation the node catches up on after a stall
STEP_SLACK = 1e-9  # credit this fraction of a step short still pays for the step


class Hold(enum.Enum):
    """Whether a scan out in lockstep holds simulated time."""

    NONE = 'none'  # no scan awaits its answer: time may go on
    WAITING = 'waiting'  # a scan awaits its answer, within the timeout
    TIMED_OUT = 'timed_out'  # no answer came within the timeout: no longer awaited


class Pacing:
    """Simulated time credit from the wall clock; in lockstep, the scan awaiting its answer."""

    def __init__(self, dt_s: float, scan_period_s: float, lockstep: bool, now_s: float):
        self.dt_s = dt_s  # [s] one physics step
        self.scan_period_s = scan_period_s  # [s] simulated time between scans
        self.lockstep = lockstep
        self.started = False  # the first scan went out
        self.credit_s = 0.0  # [s] simulated time the pacing allows ahead
        self.awaiting_answer = False  # lockstep: a scan is out, no cmd_vel yet
        self.discard_answer = False  # lockstep: that scan was taken before a reset
        self._last_wall_s = now_s  # [s] wall time of the last tick
        self._scan_wall_s = 0.0  # [s] wall time the last scan went out

    def tick(self, now_s: float) -> float:
        """Return the wall time [s] elapsed since the last tick."""
        elapsed, self._last_wall_s = now_s - self._last_wall_s, now_s
        return elapsed

    def hold(self, now_s: float, timeout_s: float) -> Hold:
        """Tell whether a scan awaiting its answer holds time; give up on it after timeout_s."""
        if not self.awaiting_answer:
            return Hold.NONE
        if now_s - self._scan_wall_s < timeout_s:
            return Hold.WAITING
        self.awaiting_answer = False
        return Hold.TIMED_OUT

    def add_credit(self, elapsed_s: float, real_time_factor: float) -> bool:
        """Credit the simulated time of elapsed_s wall seconds; return True if it was capped."""
        self.credit_s += elapsed_s * real_time_factor
        most = max(self.scan_period_s, MAX_LAG_WALL_S * real_time_factor)
        if self.credit_s > most:
            self.credit_s = most
            return True
        return False

    def take_step(self) -> bool:
        """Spend one physics step of credit; return False when the credit does not pay for it."""
        if self.credit_s < self.dt_s * (1.0 - STEP_SLACK):
            return False
        self.credit_s -= self.dt_s
        return True

    def scan_out(self, now_s: float):
        """Note that a scan went out; in lockstep time now waits for its answer."""
        if self.lockstep:
            self.awaiting_answer = True
            self._scan_wall_s = now_s

    def answer(self) -> tuple[bool, bool]:
        """Take a cmd_vel: return whether it answered a scan, and whether to discard it."""
        answered, self.awaiting_answer = self.awaiting_answer, False
        discard = self.discard_answer and answered
        if discard:
            self.discard_answer = False
        return answered, discard

    def reset(self):
        """Note a reset of the world: the answer to the scan out, if any, is to be discarded."""
        self.discard_answer = self.awaiting_answer
