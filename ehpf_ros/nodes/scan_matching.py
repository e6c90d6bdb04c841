"""
The planner's pairing of each scan with the pose of its stamp, from the odometry received.

A scan whose odometry has not come yet waits for odometry at or after its stamp (one scan at a
time: a newer scan sends the waiting one on with what there is), and for at most ``wait_s``
wall seconds; it is then planned on with a pose from the :class:`PoseBuffer`, or refused saying
why. A scan stamped more than ``odom_timeout_s`` after the newest odometry is refused at once.
It knows nothing of ROS: stamps are plain seconds, scans are whatever the caller passes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehpf_ros.nodes.pose_buffer import PoseBuffer


@dataclass(frozen=True)
class Matched:
    """A scan with the pose of its stamp, or the reason it has none."""

    scan: object
    arrival: float  # [s] monotonic wall time it arrived
    pose: np.ndarray | None  # (x, y, yaw); None when ``reason`` says why not
    reason: str = ''


class ScanMatcher:
    """Scans paired with the odometry of their instant; one waits while odometry is behind."""

    def __init__(self, poses: PoseBuffer, odom_frame: str, odom_timeout_s: float,
                 wait_s: float):
        self.poses = poses
        self.odom_frame = odom_frame
        self.odom_timeout_s = odom_timeout_s
        self.wait_s = wait_s  # [s] wall time a scan waits for odometry at or after its stamp
        self.base_frame = ''  # the odometry's child frame, once odometry came
        self.pending = None  # (scan, stamp [s], arrival wall [s]) waiting for its odometry
        self._bad_odom = None  # (stamp [s], why) of non-finite odometry newer than the poses

    def add_odometry(self, stamp_s: float, pose: np.ndarray, frame: str,
                     child: str) -> Matched | None:
        """Keep an odometry's pose (or why it is bad); return the waiting scan it lets go on."""
        if frame not in ('', self.odom_frame):
            self._bad_odom = (stamp_s, f"odometry at {stamp_s:.3f} s in frame '{frame}' "
                              f"ignored: expected '{self.odom_frame}' (odom_frame)")
        elif self.poses.add(stamp_s, pose):
            self.base_frame = child or self.base_frame
            self._bad_odom = None
        else:
            self._bad_odom = (stamp_s, f'odometry at {stamp_s:.3f} s is not a finite pose '
                              f'{tuple(pose.tolist())}')
        if self.pending is not None and self._odom_reached(self.pending[1]):
            return self._take_pending()
        return None

    def add_scan(self, scan, stamp: float, arrival: float) -> list[Matched]:
        """Return, in order, the waiting scan (a newer came) and this one, unless it waits."""
        matched = []
        if self.pending is not None:
            # A newer scan came first: the one waiting goes on with what there is.
            matched.append(self._take_pending())
        if self._odom_reached(stamp):
            matched.append(self._resolve(scan, stamp, arrival))
        elif len(self.poses) and stamp - self.poses.newest_s > self.odom_timeout_s:
            matched.append(Matched(scan, arrival, None, (
                f'odometry is stale: the newest is {stamp - self.poses.newest_s:.3f} s older '
                f'than the scan of {stamp:.3f} s (odom_timeout_s {self.odom_timeout_s:g} s); '
                'stopping')))
        else:
            self.pending = (scan, stamp, arrival)
        return matched

    def expire(self, now: float) -> Matched | None:
        """Return the waiting scan once it has waited ``wait_s``: extrapolated, or refused."""
        if self.pending is not None and now - self.pending[2] > self.wait_s:
            return self._take_pending()
        return None

    def _odom_reached(self, stamp: float) -> bool:
        """Tell whether odometry at or after ``stamp`` came (a good one, or a bad one)."""
        return self.poses.newest_s >= stamp or (self._bad_odom is not None
                                                and self._bad_odom[0] >= stamp)

    def _take_pending(self) -> Matched:
        scan, stamp, arrival = self.pending
        self.pending = None
        return self._resolve(scan, stamp, arrival)

    def _resolve(self, scan, stamp: float, arrival: float) -> Matched:
        """Return a scan with its pose from the odometry kept, or refused saying why."""
        if self._bad_odom is not None and self._bad_odom[0] >= stamp:
            return Matched(scan, arrival, None, f'{self._bad_odom[1]}: scan of {stamp:.3f} s '
                           'ignored, stopping')
        lookup = self.poses.lookup(stamp)
        if lookup.found:
            return Matched(scan, arrival, lookup.pose)
        return Matched(scan, arrival, None, f'{lookup.reason}; stopping')
