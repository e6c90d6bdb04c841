"""One accepted scan as a planner reads it: its returns at once, its local problem on demand."""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.spatial import cKDTree

from ehpf_ros.planning.local_planner import PlannerConfig
from ehpf_ros.planning.local_problem import (line_samples, LocalProblem, pose_local_problem,
                                             Recall, sense_scan, SensedScan)
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.world.model import wrap_angle
from ehpf_ros.world.scan import hit_points, MAX_WEDGE_INCREMENTS


def arcs_near(problem: LocalProblem, points: np.ndarray, radius_m: float) -> list[int]:
    """Return the indices of the frontier arcs with a position within ``radius_m`` of a point."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        return []
    return [i for i, arc in enumerate(problem.arcs)
            if np.linalg.norm(arc.points[:, None, :] - points[None], axis=-1).min() <= radius_m]


class ScanView:
    """
    One accepted scan as the navigator reads it: its returns at once, the local problem lazily.

    Most scans only track the segment: whether a new return blocks it, how near the walls are,
    whether the goal (a later via point) may have come into view. The returns alone answer
    those (:meth:`blocks`, :meth:`clearance`, :meth:`may_be_reachable`); the full local problem
    (:func:`ehpf_ros.planning.local_problem.build_local_problem`, most of a tracking scan's time)
    is built on the first use of :attr:`problem`, and :attr:`build_ms` says what it cost.
    """

    def __init__(self, pose, angles_body: np.ndarray, ranges: np.ndarray, cleaned: np.ndarray,
                 range_min_m: float, robot: RobotModel, config: PlannerConfig,
                 recall: Recall | None = None, known_hits: np.ndarray | None = None):
        self.pose = pose
        self.recall = recall  # what earlier scans showed (build_local_problem)
        # (H, 2) [m] the returns of the earlier scans (SensedMap.returns)
        self.known_hits = np.zeros((0, 2)) if known_hits is None else known_hits
        self.robot_xy = np.array(pose[:2], dtype=float)
        self.angles_world = angles_body + pose[2]
        self.cleaned = cleaned
        self.robot = robot
        self.config = config
        self.hits = hit_points(self.robot_xy, self.angles_world, cleaned)
        self._tree = cKDTree(self.hits) if len(self.hits) else None
        self.moving = np.zeros(len(self.hits), dtype=bool)  # which hits are of what moves
        self._standing_tree = self._tree
        self._build = (pose, angles_body, ranges, range_min_m)
        self._problem: LocalProblem | None = None
        self._sensed: SensedScan | None = None
        self.build_ms = 0.0

    @property
    def built(self) -> bool:
        """Whether the local problem has been built."""
        return self._problem is not None

    @property
    def problem(self) -> LocalProblem:
        """Return the scan's local problem, building it on first use."""
        if self._problem is None:
            started = time.perf_counter()
            self._problem = self.problem_with_margin(self.config.wall_margin_m)
            self.build_ms = (time.perf_counter() - started) * 1e3
        return self._problem

    def problem_with_margin(self, wall_margin_m: float,
                            partial_cells: bool = False) -> LocalProblem:
        """
        Return the scan's local problem with another wall margin [m] (posed on each call).

        What the scan shows apart from the margin (:class:`SensedScan`: the sweep, the recalled
        cells, the walls' distances) is read once and shared by every margin.
        """
        if self._sensed is None:
            pose, angles_body, ranges, range_min_m = self._build
            self._sensed = sense_scan(pose, angles_body, ranges, self.robot.sensor.range_m,
                                      self.robot.sensor.fov_rad, self.robot.radius_m,
                                      self.config.resolution_m, range_min_m, self.recall)
        return pose_local_problem(self._sensed, wall_margin_m, self.config.shadow_frontiers,
                                  self.config.shadow_clearance_m, partial_cells)

    def set_moving(self, moving_beams: np.ndarray):
        """Say which beams hit what moves (:mod:`ehpf_ros.learning.moving_returns`)."""
        self.moving = np.asarray(moving_beams, dtype=bool)[np.isfinite(self.cleaned)]
        if not self.moving.any():  # the usual scan: what stands is every return
            self._standing_tree = self._tree
            return
        standing = self.hits[~self.moving]
        self._standing_tree = cKDTree(standing) if len(standing) else None

    def hit_distance(self, points, standing: bool = False) -> np.ndarray:
        """
        Return the distance [m] of each (x, y) point to the nearest return (inf if none).

        ``standing``: to the nearest return of what stands, leaving out what moves.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        tree = self._standing_tree if standing else self._tree
        if tree is None:
            return np.full(len(points), math.inf)
        return tree.query(points)[0]

    def clearance(self) -> float:
        """Return the distance [m] between the robot's edge and the nearest return."""
        return float(self.hit_distance(self.robot_xy)[0]) - self.robot.radius_m

    def blocks(self, segment: np.ndarray, standing: bool = False) -> bool:
        """
        Return whether a return of this scan blocks the (remaining) segment.

        Blocked when some point of the segment comes closer to a return than the robot radius,
        or than the segment's start already is (a robot brushing a wall may still drive away
        from it). ``standing``: only a return of what stands blocks it.
        """
        points = np.asarray(segment, dtype=float).reshape(-1, 2)
        if len(points) == 0 or (self._standing_tree if standing else self._tree) is None:
            return False
        resolution = self.config.resolution_m
        samples = np.vstack([line_samples(a, b, resolution)
                             for a, b in zip(points[:-1], points[1:])]) if len(points) > 1 \
            else points
        d = self.hit_distance(samples, standing)
        limit = min(self.robot.radius_m, d[0] - resolution / 2)
        return bool(np.any(d < limit))

    def may_be_reachable(self, point) -> bool:
        """
        Return False only if ``point`` cannot lie in the local problem's reachable cells.

        Reachable cells are sensed: the robot's own disk, or swept cells, whose centre lies
        inside a wedge between two adjacent beams that both reach past it
        (:func:`ehpf_ros.planning.local_problem.sweep`). So, allowing for the half cell diagonal
        between a point and its cell centre, a point beyond the range, or one that no beam at most
        a wedge and a half off its bearing reaches, is not reachable, unless earlier scans saw it
        free (``recall``). True means: build the problem and ask it.
        """
        slack = self.config.resolution_m * math.sqrt(0.5)
        offset = np.asarray(point, dtype=float).reshape(2) - self.robot_xy
        distance = float(np.hypot(offset[0], offset[1]))
        if distance <= self.robot.radius_m + slack:
            return True
        if distance >= self.robot.sensor.range_m + slack:
            return False
        if self.recall is not None and self.recall(np.reshape(point, (1, 2)))[0][0]:
            return True
        start = np.sort(np.mod(self.angles_world, 2.0 * math.pi))
        width = np.mod(np.roll(start, -1) - start, 2.0 * math.pi)
        increment = float(np.median(width[width > 0.0])) if np.any(width > 0.0) else math.pi
        window = MAX_WEDGE_INCREMENTS * increment + math.asin(min(1.0, slack / distance)) + 1e-9
        off_bearing = np.abs(wrap_angle(self.angles_world - math.atan2(offset[1], offset[0])))
        reach = np.where(np.isnan(self.cleaned), 0.0,
                         np.minimum(self.cleaned, self.robot.sensor.range_m))
        return bool(np.any(reach[off_bearing <= window] >= distance - slack))
