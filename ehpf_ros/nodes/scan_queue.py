"""
The optimiser's scans waiting for the odometry of their stamp, and the poses they are given.

Unlike the planner's :class:`~ehpf_ros.nodes.scan_matching.ScanMatcher`, which plans on one scan
at a time, bounds its wait in wall time and stops on bad odometry, the optimiser only builds a
map: up to ``depth`` scans wait, in arrival order, for odometry at or after their stamp, and an
odometry that is not a pose is left out. When more than ``depth`` wait, the oldest goes on with
what the :class:`PoseBuffer` gives (a pose extrapolated within its limit, or why there is none).
It knows nothing of ROS: stamps are plain seconds, scans whatever the caller passes.
"""

from __future__ import annotations

import numpy as np

from ehpf_ros.nodes.pose_buffer import PoseBuffer, PoseLookup


class ScanQueue:
    """Scans in arrival order waiting for odometry at or after their stamp, at most ``depth``."""

    def __init__(self, poses: PoseBuffer, depth: int):
        self.poses = poses
        self.depth = depth
        self.waiting: list[tuple[object, float]] = []  # (scan, stamp [s]) in arrival order

    def add_pose(self, stamp_s: float, pose: np.ndarray) -> list[tuple[object, PoseLookup]] | None:
        """Keep an odometry's pose; return the scans it lets go on (None: not a pose, left out)."""
        if not self.poses.add(stamp_s, pose):
            return None
        newest = self.poses.newest_s
        going = [(scan, stamp) for scan, stamp in self.waiting if stamp <= newest]
        self.waiting = [(scan, stamp) for scan, stamp in self.waiting if stamp > newest]
        return [(scan, self.poses.lookup(stamp)) for scan, stamp in going]

    def add_scan(self, scan, stamp_s: float) -> list[tuple[object, PoseLookup]]:
        """Return this scan with its pose, else the oldest waiting once too many wait, or none."""
        if stamp_s <= self.poses.newest_s:
            return [(scan, self.poses.lookup(stamp_s))]
        self.waiting.append((scan, stamp_s))
        if len(self.waiting) > self.depth:
            oldest, stamp = self.waiting.pop(0)  # extrapolated, or left out
            return [(oldest, self.poses.lookup(stamp))]
        return []
