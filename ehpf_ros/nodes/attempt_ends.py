"""
The optimiser's attempts as the planner reports them: the one in progress, its end, new runs.

The planner sends the whole driven path and projected points of the attempt so far with every
status. A status that ends attempt k (once per k), or the waiting status that follows a goal
reached (repeated while the planner waits for the route, so that an optimiser that was down at
the end hears it), is recorded once the path and points of its
instant (stamped at or after it) are in, or with the latest ones received when they are late;
until then it is pending. A status with a lower attempt number or an earlier stamp than the
last attempt end handled starts a new run. The memory's status text records the last attempt
end handled (:mod:`ehpf_ros.nodes.memory_keeper`). It knows nothing of ROS: stamps are integer
nanoseconds, paths and points numpy arrays.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ehpf_ros.learning.evolution import Attempt
from ehpf_ros.nodes.memory_keeper import (MemoryKeeper, NANOSECONDS_PER_SECOND,
                                          parse_status_record, status_record)
from ehpf_ros.planning.status import PlannerState, PlannerStatus


def attempt_end(status: PlannerStatus) -> PlannerStatus | None:
    """
    Return the attempt end a status tells of, None if it tells of none.

    A status that ends an attempt tells of its own end; a planner waits for the route only after
    a goal reached, so its waiting status tells of that goal reached, at the same instant.
    """
    if status.state.ends_attempt:
        return status
    if status.state is PlannerState.WAITING_FOR_ROUTE:
        return dataclasses.replace(status, state=PlannerState.GOAL_REACHED)
    return None


class AttemptEnds:
    """The attempt in progress and the attempt end awaiting its path and points, in the memory."""

    def __init__(self, keeper: MemoryKeeper):
        self.keeper = keeper
        record = parse_status_record(keeper.memory.status)
        # The last attempt end handled: (attempt, stamp [ns]), None before the first.
        self.last_end = None if record is None else (record.attempt, record.stamp_ns)
        self.path: tuple[int, np.ndarray] | None = None  # latest (stamp [ns], points)
        self.points: tuple[int, np.ndarray] | None = None
        self.pending: tuple[PlannerStatus, int] | None = None  # attempt end being waited on

    @property
    def last_stamp_ns(self) -> int:
        """Return the stamp [ns] of the last attempt end handled, 0 before the first."""
        return 0 if self.last_end is None else self.last_end[1]

    def add_path(self, stamp_ns: int, path: np.ndarray) -> bool:
        """Keep the latest driven path; return True when it completes the pending attempt end."""
        self.path = (stamp_ns, path)
        return self._note_current(stamp_ns)

    def add_points(self, stamp_ns: int, points: np.ndarray) -> bool:
        """Keep the latest projected points; return True when they complete the pending end."""
        self.points = (stamp_ns, points)
        return self._note_current(stamp_ns)

    def _note_current(self, stamp_ns: int) -> bool:
        """Keep the attempt in progress in the memory; tell whether the pending end is ready."""
        if self.pending is not None:
            return self.ready()
        if self.last_end is None or stamp_ns > self.last_end[1]:
            self.keeper.memory.current = self._so_far(reached_goal=False)
            self.keeper.dirty = True
        return False

    def _so_far(self, reached_goal: bool) -> Attempt:
        """Return the attempt from the latest path and projected points (memory's if none)."""
        current = self.keeper.memory.current
        path = (self.path[1] if self.path is not None
                else current.driven_path if current is not None else np.zeros((0, 2)))
        points = (self.points[1] if self.points is not None
                  else current.projected_points if current is not None else np.zeros((0, 2)))
        return Attempt(projected_points=points, driven_path=path, reached_goal=reached_goal)

    def start_new_run(self, status: PlannerStatus, stamp_ns: int) -> tuple[int, int] | None:
        """Start a new run if the status comes before the last end handled; return that end."""
        last = self.last_end
        if last is None or (status.attempt >= last[0] and stamp_ns >= last[1]):
            return None
        self.last_end = None
        # What came later than this status belongs to the run before.
        if self.path is not None and self.path[0] > stamp_ns:
            self.path = None
        if self.points is not None and self.points[0] > stamp_ns:
            self.points = None
        return last

    def is_new_end(self, status: PlannerStatus) -> bool:
        """Tell whether a status ends an attempt whose end is neither handled nor pending."""
        if not status.state.ends_attempt:
            return False
        if self.last_end is not None and status.attempt <= self.last_end[0]:
            return False  # this attempt's end was handled already
        return self.pending is None or self.pending[0].attempt != status.attempt

    def await_data(self, status: PlannerStatus, stamp_ns: int) -> bool:
        """Make an attempt end pending; return True when its path and points are in already."""
        self.pending = (status, stamp_ns)
        return self.ready()

    def ready(self) -> bool:
        """Tell whether the path and points of the pending attempt end's instant are in."""
        return self.pending is not None and all(
            latest is not None and latest[0] >= self.pending[1]
            for latest in (self.path, self.points))

    def record(self) -> tuple[PlannerStatus, int]:
        """Add the pending attempt to the memory, marked as its route not evolved; return it."""
        status, stamp_ns = self.pending
        self.pending = None
        memory = self.keeper.memory
        memory.attempts.append(self._so_far(status.state is PlannerState.GOAL_REACHED))
        memory.current = None
        self.last_end = (status.attempt, stamp_ns)
        self.path = self.points = None
        memory.status = status_record(status, stamp_ns, evolving=True)
        self.keeper.dirty = True
        return status, stamp_ns

    def unevolved(self) -> tuple[PlannerStatus, int] | None:
        """Return the attempt end the memory marks as recorded, its route not evolved yet."""
        record = parse_status_record(self.keeper.memory.status)
        if record is None or not record.evolving:
            return None
        return (PlannerStatus(record.state, record.attempt,
                              record.stamp_ns / NANOSECONDS_PER_SECOND), record.stamp_ns)

    def evolved(self, status: PlannerStatus, stamp_ns: int):
        """Mark in the memory that the route after that attempt end is evolved, or given up."""
        self.keeper.memory.status = status_record(status, stamp_ns)
        self.keeper.dirty = True
