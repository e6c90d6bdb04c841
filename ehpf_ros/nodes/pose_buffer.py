"""
The robot's pose at any instant from the odometry it published: interpolated, or briefly ahead.

A robot's odometry and its scans come at rates and with delays of their own, so a scan is rarely
stamped at the instant of an odometry message. :class:`PoseBuffer` keeps the recent stamped
poses (x [m], y [m], yaw [rad], REP 103) and answers the pose at a stamp [s]: interpolated
between the two poses around it (yaw along the shorter way round the circle), or, outside the
poses kept, extrapolated from the two nearest ones by at most ``max_extrapolation_s``. When it
cannot answer, :class:`PoseLookup` says why: no pose yet, a stamp too far before the oldest
pose kept, or too far after the newest. It knows nothing of ROS: stamps are plain seconds, so
that simulated, wall-clock and any other robot time work alike.
"""

from __future__ import annotations

import bisect
import enum
import math
from dataclasses import dataclass

import numpy as np

from ehpf_ros.world.model import wrap_angle

MAX_EXTRAPOLATION_S = 0.1  # [s] a pose is extrapolated at most this far beyond the poses kept
KEEP_S = 5.0  # [s] poses older than the newest by more than this are dropped
MAX_POSES = 2000  # poses kept at most (a 400 Hz odometry over KEEP_S)


class LookupFailure(enum.Enum):
    """Why no pose could be given for a stamp."""

    EMPTY = 'no odometry yet'
    TOO_OLD = 'older than the odometry kept'
    TOO_FAR_AHEAD = 'newer than the odometry by more than the extrapolation allowed'


@dataclass(frozen=True)
class PoseLookup:
    """The answer of :meth:`PoseBuffer.lookup`: a pose, or why there is none."""

    stamp_s: float
    pose: np.ndarray | None  # (x, y, yaw); None when ``failure`` says why
    failure: LookupFailure | None = None
    beyond_s: float = 0.0  # [s] how far past the poses kept it extrapolated (0 inside them)
    newest_s: float = -math.inf  # [s] stamp of the newest pose kept
    oldest_s: float = math.inf  # [s] stamp of the oldest pose kept

    @property
    def found(self) -> bool:
        """Whether a pose was given."""
        return self.pose is not None

    @property
    def reason(self) -> str:
        """Return one line saying why there is no pose ('' when there is one)."""
        if self.failure is None:
            return ''
        if self.failure is LookupFailure.EMPTY:
            return f'no odometry for the stamp {self.stamp_s:.3f} s: {self.failure.value}'
        if self.failure is LookupFailure.TOO_OLD:
            return (f'no odometry for the stamp {self.stamp_s:.3f} s: '
                    f'{self.oldest_s - self.stamp_s:.3f} s {self.failure.value} (from '
                    f'{self.oldest_s:.3f} s)')
        return (f'no odometry for the stamp {self.stamp_s:.3f} s: the newest is '
                f'{self.stamp_s - self.newest_s:.3f} s older, more than the extrapolation '
                'allowed')


def interpolate_pose(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """Return the pose ``fraction`` of the way from a to b (any real fraction extrapolates)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    turn = float(wrap_angle(b[2] - a[2]))
    return np.array([a[0] + fraction * (b[0] - a[0]), a[1] + fraction * (b[1] - a[1]),
                     float(wrap_angle(a[2] + fraction * turn))])


class PoseBuffer:
    """Recent stamped poses, and the pose at a given stamp (see the module docstring)."""

    def __init__(self, max_extrapolation_s: float = MAX_EXTRAPOLATION_S, keep_s: float = KEEP_S,
                 max_poses: int = MAX_POSES):
        if not max_extrapolation_s >= 0.0:
            raise ValueError(f'max_extrapolation_s must be >= 0, got {max_extrapolation_s}')
        self.max_extrapolation_s = float(max_extrapolation_s)
        self.keep_s = float(keep_s)
        self.max_poses = int(max_poses)
        self._stamps: list[float] = []  # increasing
        self._poses: list[np.ndarray] = []

    def __len__(self) -> int:
        """Return how many poses are kept."""
        return len(self._stamps)

    @property
    def newest_s(self) -> float:
        """Return the stamp [s] of the newest pose, -inf when empty."""
        return self._stamps[-1] if self._stamps else -math.inf

    @property
    def oldest_s(self) -> float:
        """Return the stamp [s] of the oldest pose kept, inf when empty."""
        return self._stamps[0] if self._stamps else math.inf

    def clear(self):
        """Forget every pose."""
        self._stamps.clear()
        self._poses.clear()

    def add(self, stamp_s: float, pose) -> bool:
        """
        Keep a pose (x, y, yaw) stamped ``stamp_s``; return False if it was not finite.

        Poses may come out of order; one with the stamp of a kept pose replaces it. Poses older
        than the newest by more than ``keep_s``, and the oldest beyond ``max_poses``, go. A
        pose that much older than the newest says that time went back (a restarted simulation,
        a replayed log): the buffer starts again from it.
        """
        pose = np.asarray(pose, dtype=float).reshape(-1)
        stamp_s = float(stamp_s)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)) or not math.isfinite(stamp_s):
            return False
        if self._stamps and stamp_s < self._stamps[-1] - self.keep_s:
            self.clear()
        index = bisect.bisect_left(self._stamps, stamp_s)
        if index < len(self._stamps) and self._stamps[index] == stamp_s:
            self._poses[index] = pose
        else:
            self._stamps.insert(index, stamp_s)
            self._poses.insert(index, pose)
        keep_from = bisect.bisect_left(self._stamps, self._stamps[-1] - self.keep_s)
        keep_from = max(keep_from, len(self._stamps) - self.max_poses)
        if keep_from > 0:
            del self._stamps[:keep_from]
            del self._poses[:keep_from]
        return True

    def lookup(self, stamp_s: float) -> PoseLookup:
        """Return the pose at ``stamp_s`` [s], or why there is none (:class:`PoseLookup`)."""
        stamp_s = float(stamp_s)
        kept = dict(newest_s=self.newest_s, oldest_s=self.oldest_s)
        if not self._stamps:
            return PoseLookup(stamp_s, None, LookupFailure.EMPTY, **kept)
        index = bisect.bisect_left(self._stamps, stamp_s)
        if index < len(self._stamps) and self._stamps[index] == stamp_s:
            return PoseLookup(stamp_s, self._poses[index].copy(), **kept)
        if 0 < index < len(self._stamps):
            return PoseLookup(stamp_s, self._between(index - 1, index, stamp_s), **kept)
        beyond = self._stamps[0] - stamp_s if index == 0 else stamp_s - self._stamps[-1]
        if beyond > self.max_extrapolation_s:
            failure = LookupFailure.TOO_OLD if index == 0 else LookupFailure.TOO_FAR_AHEAD
            return PoseLookup(stamp_s, None, failure, beyond, **kept)
        if len(self._stamps) == 1:
            return PoseLookup(stamp_s, self._poses[0].copy(), beyond_s=beyond, **kept)
        pair = (0, 1) if index == 0 else (len(self._stamps) - 2, len(self._stamps) - 1)
        return PoseLookup(stamp_s, self._between(*pair, stamp_s), beyond_s=beyond, **kept)

    def _between(self, i: int, j: int, stamp_s: float) -> np.ndarray:
        span = self._stamps[j] - self._stamps[i]
        return interpolate_pose(self._poses[i], self._poses[j],
                                (stamp_s - self._stamps[i]) / span)
