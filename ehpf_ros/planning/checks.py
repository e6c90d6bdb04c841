"""
What a planner refuses, and why: goals, scans and poses it cannot use, goals walls enclose.

Each check returns the reason in words (or a verdict) and changes nothing; the navigator decides
what follows (:mod:`ehpf_ros.planning.navigator`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.local_planner import PlannerConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.scan_view import ScanView
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.model import bound_segments, wrap_angle
from ehpf_ros.world.scan import check_scan, clean_ranges, LoneReturns, ScanError

EXPECTED_RETURN_SLACK_M = 0.1  # [m] a known wall this far inside the range must give a return
# Occupied cells in view within the range that call for a return: one or two may be a noisy
# reading's (a lidar with 5 cm of noise marks cells 15 to 20 cm before a wall just beyond its
# range, and standing still, refused, the robot would never see why); a wall is many cells.
MIN_EXPECTED_CELLS = 5
# [s] a wall last seen longer ago than this, and before the attempt began, may have gone (a door
# opened, a wall taken away between attempts): it no longer calls for a return
EXPECTED_RECENT_S = 10.0
# [m] odometry this far outside the workspace bounds is a fault (the outer walls lie on them)
POSE_BOUNDS_SLACK_M = 1.0
ENCLOSURE_NOISE_M = 0.01  # [m] range noise allowed for before sensed walls count as closed
ENCLOSURE_SEED_CELLS = 2.0  # the robot (goal) side is the passable cells this near to it


class Refusal(NamedTuple):
    """A scan that cannot be used: the stamp [s] to report it at, and why."""

    stamp_s: float
    reason: str


def goal_problem(robot: RobotModel, sensed: SensedMap, goal: np.ndarray) -> str:
    """Return why a goal cannot be accepted, or '' if it can."""
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        return f'goal {goal.tolist()} is not a finite (x, y)'
    x0, y0, x1, y1 = robot.bounds
    if not (x0 < goal[0] < x1 and y0 < goal[1] < y1):
        return (f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies outside the bounds '
                f'[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}]')
    inside = robot.wall_thickness_m / 2.0 + robot.radius_m
    edge = min(goal[0] - x0, x1 - goal[0], goal[1] - y0, y1 - goal[1])
    if edge <= inside:
        return (f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies inside the outer wall for the '
                f'robot: {edge:.2f} m from the bounds, needs more than {inside:.2f} m')
    if sensed.occupied.any():
        distance = float(sensed.distance_function()(goal[None])[0])
        if distance <= robot.radius_m:
            return (f'goal ({goal[0]:.2f}, {goal[1]:.2f}) lies inside a sensed obstacle '
                    f'for the robot: {distance:.2f} m from it, radius '
                    f'{robot.radius_m:g} m')
    return ''


def read_scan(robot: RobotModel, config: PlannerConfig, sensed: SensedMap, stamp_s: float,
              last_stamp_s: float | None, pose, angles_body, ranges,
              range_min_m: float, attempt_began_s: float | None = None,
              lone: LoneReturns | None = None, noise_std_m: float = 0.0) -> ScanView | Refusal:
    """
    Return the scan as a :class:`ScanView`, or the :class:`Refusal` that says why it is unusable.

    Refused: a scan with a non-finite stamp or not newer than the last one used, a non-finite
    pose or one more than :data:`POSE_BOUNDS_SLACK_M` outside the bounds, a malformed scan (no
    beams, lengths that disagree, beams in fewer than two directions, no valid beam), and a scan
    without a single return where a known wall lies in view within the range: one seen in this
    attempt (which began at ``attempt_began_s``; None: every known wall counts) or within
    :data:`EXPECTED_RECENT_S`. Lone returns that ``lone`` does not confirm read as invalid
    beams (:class:`ehpf_ros.world.scan.LoneReturns`, with ``noise_std_m`` [m] of range noise).
    """
    stamp_s = float(stamp_s)
    if not math.isfinite(stamp_s):
        return Refusal(last_stamp_s or 0.0, f'scan stamped {stamp_s} s: not a finite time; '
                       'ignored, stopping')
    if last_stamp_s is not None and not stamp_s > last_stamp_s:
        return Refusal(stamp_s, f'scan stamped {stamp_s:.3f} s is not newer than the last one '
                       f'used ({last_stamp_s:.3f} s): ignored, stopping')
    try:
        pose = tuple(float(v) for v in pose)
    except (TypeError, ValueError):
        pose = (math.nan,) * 3
    if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
        return Refusal(stamp_s, f'odometry at {stamp_s:.3f} s is not a finite pose {pose}: '
                       'scan ignored, stopping')
    xmin, ymin, xmax, ymax = robot.bounds
    if not (xmin - POSE_BOUNDS_SLACK_M <= pose[0] <= xmax + POSE_BOUNDS_SLACK_M
            and ymin - POSE_BOUNDS_SLACK_M <= pose[1] <= ymax + POSE_BOUNDS_SLACK_M):
        return Refusal(stamp_s, f'odometry at {stamp_s:.3f} s puts the robot at '
                       f'({pose[0]:.6g}, {pose[1]:.6g}), outside the workspace '
                       f'{robot.bounds}: scan ignored, stopping')
    try:
        angles_body, ranges = check_scan(angles_body, ranges)
    except ScanError as error:
        return Refusal(stamp_s, f'scan at {stamp_s:.3f} s refused: {error}; stopping')
    if len(np.unique(np.mod(angles_body, 2.0 * math.pi))) < 2:
        return Refusal(stamp_s, f'scan at {stamp_s:.3f} s refused: its beams span no field of '
                       'view (fewer than two directions); stopping')
    cleaned = clean_ranges(ranges, range_min_m, robot.sensor.range_m)
    if lone is not None:
        cleaned = lone.confirmed(stamp_s, pose[:2], angles_body + pose[2], cleaned, noise_std_m,
                                 sensed.distance_at)
    if np.isnan(cleaned).all():
        return Refusal(stamp_s, f'scan at {stamp_s:.3f} s refused: no valid beam among the '
                       f'{len(cleaned)} of the scan (all NaN); stopping')
    view = ScanView(pose, angles_body, cleaned, cleaned, range_min_m, robot, config,
                    recall=sensed.recall, known_hits=sensed.returns.points)
    if len(view.hits) == 0:
        since = -math.inf if attempt_began_s is None else min(attempt_began_s,
                                                              stamp_s - EXPECTED_RECENT_S)
        nearest = expected_return(robot, pose, view.angles_world, sensed, since)
        if nearest < robot.sensor.range_m - EXPECTED_RETURN_SLACK_M:
            return Refusal(stamp_s, f'scan at {stamp_s:.3f} s refused: no beam returned, yet a '
                           f'known wall lies {nearest:.2f} m away in view (range '
                           f'{robot.sensor.range_m:g} m): sensor fault? stopping')
    return view


def goal_enclosed(sensed: SensedMap, start_xy, goal_xy, robot_radius_m: float,
                  outer_wall_thickness_m: float = 0.0, noise_std_m: float = 0.0) -> bool:
    """
    Return whether the sensed walls alone leave the disk robot no way from start to goal.

    True only when no world that agrees with the map lets the robot through: unknown cells
    count as passable, and a cell is closed only when its centre lies nearer than the robot
    radius (without any wall margin) less a cell diagonal, :data:`ENCLOSURE_NOISE_M` and the
    range noise of the scans (``noise_std_m`` [m]: the map keeps returns it threw towards the
    robot, smoothed; :func:`ehpf_ros.world.scan.denoise_ranges`) to an occupied cell or to
    the outer walls (on the grid's edge, ``outer_wall_thickness_m`` thick, known before they
    are seen). A return lies within half a cell diagonal of its cell's centre, and so does
    every point of a path of the centre of the cell it crosses, so a gap the disk fits through
    is never closed; gaps narrower than the robot by more than that slack are. Connectivity
    is 8-neighbour (again on the open side). The robot's (goal's) side is every passable cell
    within :data:`ENCLOSURE_SEED_CELLS` of it; with none on either side there is no verdict
    (False): the other checks decide.
    """
    resolution = sensed.grid.resolution
    closed_within = (robot_radius_m - resolution * math.sqrt(2.0) - ENCLOSURE_NOISE_M
                     - noise_std_m)

    def clear_of_the_edges(n: int) -> np.ndarray:  # of the rows (cols): far enough from both
        index = np.arange(n)
        to_edge = resolution * np.minimum(index + 0.5, n - index - 0.5)
        return to_edge - outer_wall_thickness_m / 2.0 >= closed_within

    rows, cols = sensed.grid.shape
    # Only the cells near an occupied one close: stamping those costs far less than the
    # distance transform of the whole map, on every scan that plans.
    passable = (~sensed.near_occupied(closed_within)
                & clear_of_the_edges(rows)[:, None] & clear_of_the_edges(cols)[None, :])
    labels, _ = ndimage.label(passable, structure=np.ones((3, 3), dtype=bool))
    sides = []
    reach = int(math.ceil(ENCLOSURE_SEED_CELLS))
    offsets = np.stack(np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1),
                                   indexing='ij'), axis=-1).reshape(-1, 2)
    for point in (start_xy, goal_xy):
        point = np.asarray(point, dtype=float).reshape(2)
        cells = sensed.grid.cell_of(point) + offsets
        cells = cells[sensed.grid.contains(cells)]
        near = np.linalg.norm(sensed.grid.centre_of(cells) - point, axis=1) \
            <= ENCLOSURE_SEED_CELLS * resolution
        cells = cells[near]
        cells = cells[passable[cells[:, 0], cells[:, 1]]]
        if len(cells) == 0:
            return False
        sides.append(set(labels[cells[:, 0], cells[:, 1]].tolist()))
    return not (sides[0] & sides[1])


def beam_through(angles_world: np.ndarray, bearings: np.ndarray,
                 half_width_rad: np.ndarray) -> np.ndarray:
    """Return whether a beam passes within ``half_width_rad`` [rad] of each of ``bearings``."""
    beams = np.sort(np.mod(angles_world, 2.0 * math.pi))
    bearing = np.mod(bearings, 2.0 * math.pi)
    after = np.searchsorted(beams, bearing) % len(beams)
    off = np.minimum(np.abs(wrap_angle(bearing - beams[after - 1])),
                     np.abs(wrap_angle(beams[after] - bearing)))
    return off <= half_width_rad


def expected_return(robot: RobotModel, pose, angles_world: np.ndarray,
                    sensed: SensedMap, since_s: float = -math.inf) -> float:
    """
    Return the distance [m] of the nearest known wall in view within the range, inf if none.

    Known walls are the outer walls on the bounds and the cells that earlier scans found
    occupied, those last seen before ``since_s`` [s] left out (cells without a time count).
    Used to refuse a scan without a single return where one must have come back, so
    occupied cells count only when at least :data:`MIN_EXPECTED_CELLS` of them lie within the
    range less :data:`EXPECTED_RETURN_SLACK_M`, and only well inside the field of view: the
    return that marked a cell lies anywhere in it, and a beam must pass through it, so the
    cell's angular half-width and a beam increment are kept from either edge (a narrow sensor
    beside a wall it has just turned away from would otherwise be refused for ever, standing
    still). And a beam must pass through the cell: sparse beams (15 degrees apart) leave
    whole cells of a known wall between two of them.
    """
    bounds = WallGeometry.of(bound_segments(robot.bounds), robot.wall_thickness_m / 2)
    nearest = float(np.min(cast_rays(np.asarray(pose[:2], float), angles_world, bounds,
                                     robot.sensor.range_m), initial=np.inf))
    with np.errstate(invalid='ignore'):
        stale = sensed.seen_s < since_s
    occupied = sensed.grid.centre_of(np.argwhere(sensed.occupied & ~stale))
    if len(occupied):
        offset = occupied - np.asarray(pose[:2], float)
        distance = np.hypot(offset[:, 0], offset[:, 1])
        bearing_world = np.arctan2(offset[:, 1], offset[:, 0])
        bearing = wrap_angle(bearing_world - pose[2])
        half_cell = sensed.grid.resolution * math.sqrt(0.5)
        cell_half_width = np.arcsin(np.minimum(1.0, half_cell / np.maximum(distance, 1e-9)))
        slack = cell_half_width + robot.sensor.fov_rad / max(robot.sensor.beams - 1, 1)
        in_view = robot.sensor.full_circle | (
            np.abs(bearing) <= robot.sensor.fov_rad / 2.0 - slack)
        in_view &= distance < robot.sensor.range_m - EXPECTED_RETURN_SLACK_M
        in_view &= beam_through(angles_world, bearing_world, cell_half_width)
        if np.count_nonzero(in_view) >= MIN_EXPECTED_CELLS:
            nearest = min(nearest, float(distance[in_view].min()))
    return nearest
