"""
Progress along the current segment, and the path driven so far.

A :class:`SegmentTracker` holds the segment being driven (local field or route stretch), how
far along it pure pursuit has come and when it last got shorter, so that a robot that makes no
progress for a while is found STUCK. A :class:`DrivenPath` is the attempt's positions at its
scans, the path whose length the report gives.
"""

from __future__ import annotations

import math

import numpy as np

from ehpf_ros.planning.control import Command, ControllerConfig, track
from ehpf_ros.world.model import path_length

PROGRESS_STEP_M = 0.05  # [m] the remaining segment must shrink by this much to be progress
MIN_PATH_STEP_M = 1e-3  # [m] a pose this close to the last one is not added to the path


class DrivenPath:
    """The positions (x, y) [m] of an attempt at its scans, each at least a millimetre apart."""

    def __init__(self):
        self._points: list[np.ndarray] = []

    def add(self, xy):
        """Add a position unless it lies within :data:`MIN_PATH_STEP_M` of the last one."""
        xy = np.array(xy, dtype=float).reshape(2)
        if not self._points or np.linalg.norm(xy - self._points[-1]) > MIN_PATH_STEP_M:
            self._points.append(xy)

    def __len__(self) -> int:
        return len(self._points)

    @property
    def last(self) -> np.ndarray:
        """Return the latest position."""
        return self._points[-1]

    @property
    def length_m(self) -> float:
        """Return the length [m] of the path."""
        return path_length(np.array(self._points)) if len(self._points) > 1 else 0.0

    @property
    def points(self) -> np.ndarray:
        """Return the (N, 2) positions."""
        return np.array(self._points, dtype=float).reshape(-1, 2)


class SegmentTracker:
    """The segment being driven (N, 2), how far along it the robot is, when it last gained."""

    def __init__(self):
        self.segment: np.ndarray | None = None
        self.to_goal = False  # the segment ends at the goal (not at q_p or a via point)
        self.progress = 0  # index of the segment point pure pursuit has passed
        self.best_remaining_m = math.inf
        self.progress_stamp_s: float | None = None
        self.horizon_left_m = math.inf  # [m] of the segment left when it was last planned on
        self.narrow = False  # the segment takes a narrow way, below the wall margin

    def start(self, segment: np.ndarray, stamp_s: float, to_goal: bool, narrow: bool = False):
        """Drive a new segment from ``stamp_s`` [s] on (``narrow``: below the wall margin)."""
        self.segment = segment
        self.to_goal = to_goal
        self.narrow = narrow
        self.progress = 0
        self.best_remaining_m = path_length(segment)
        self.progress_stamp_s = stamp_s
        self.horizon_left_m = self.best_remaining_m

    def renew_horizon(self, xy):
        """Count the receding horizon from ``xy`` on: a plan there kept this segment."""
        self.horizon_left_m = path_length(self.remaining(xy))

    def drop(self):
        """Forget the segment: a new one is needed."""
        self.segment = None

    def remaining(self, xy) -> np.ndarray:
        """Return what is left of the segment from ``xy`` on (M, 2)."""
        return np.vstack([xy, self.segment[self.progress + 1:]])

    def horizon_driven(self, xy, horizon_m: float) -> bool:
        """
        Whether ``horizon_m`` [m] (> 0) of the segment was driven since it was last planned on.

        Not with less than that left: q_p is as near as the next plan's horizon would be.
        """
        if horizon_m <= 0.0:
            return False
        left_m = path_length(self.remaining(xy))
        return bool(self.horizon_left_m - left_m >= horizon_m and left_m > horizon_m)

    def stalled(self, stamp_s: float, xy, timeout_s: float) -> bool:
        """Whether the segment has not got :data:`PROGRESS_STEP_M` shorter for ``timeout_s``."""
        remaining = path_length(self.remaining(xy))
        if remaining < self.best_remaining_m - PROGRESS_STEP_M:
            self.best_remaining_m, self.progress_stamp_s = remaining, stamp_s
            return False
        return stamp_s - self.progress_stamp_s > timeout_s

    def track(self, pose, clearance_m: float, controller: ControllerConfig) -> Command:
        """Return pure pursuit's command along the segment, and keep its progress."""
        command = track(pose, self.segment, self.progress, clearance_m, controller)
        self.progress = command.progress
        return command
