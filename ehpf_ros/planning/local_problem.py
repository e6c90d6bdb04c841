"""
One scan -> the local problem: the swept region, the inflated obstacles, the frontier arcs.

How a scan is read (REP 117 ranges, the swept wedges, invalid beams) is
:mod:`ehpf_ros.world.scan`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
from typing import Callable

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ehpf_ros.learning.clearance import WALL_MARGIN_M
from ehpf_ros.world.grid import Grid
from ehpf_ros.world.scan import (beam_runs, bridge_invalid, check_scan, clean_ranges, ScanError,
                                 sweep, typical_increment)

# What earlier scans showed at some points (P, 2) [m]: (seen free, seen occupied), bool (P,) each.
Recall = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


GRID_PADDING_CELLS = 2  # unknown cells kept around the sensed disc, so its rim is a boundary
LINE_SAMPLES_PER_CELL = 3  # samples per cell when testing a straight line against a grid
WALL_CELLS = 1.5  # unswept cells within this many cells of a hit are the wall, not unknown
USABLE_INSET_CELLS = 1.5  # frontier positions lie this far inside the free C-space's rim
SHADOW_CLEARANCE = 1.0  # of the robot radius: how far free space keeps off shadows (see below)


class FrontierKind(Enum):
    """Which unknown space a frontier arc faces."""

    RIM = 'rim'  # beyond the sensor range: a run of beams with no return (the paper's arcs)
    SHADOW = 'shadow'  # inside the range, behind an obstacle's edge (see shadow_arcs)


@dataclass(frozen=True)
class FrontierArc:
    """
    A free arc of the frontier: a run of consecutive beams with no return within the range.

    ``points`` are the usable positions along it: world points at the problem's usable radius,
    in beam order, kept only where they are free C-space cells reachable from the robot.
    ``beams`` is the first and last beam index of the run in the scan's own order (inclusive;
    ``last < first`` when the run wraps through the end of a full-circle scan).
    ``obstacle_ends`` are the hit points of the beams just outside the run, the r_obst of eq. 6:
    none for a full free circle or where the run ends at the edge of the field of view or at an
    invalid beam.
    """

    points: np.ndarray  # float (P, 2) world x, y [m]
    beams: tuple[int, int]  # (-1, -1) for a shadow arc
    obstacle_ends: np.ndarray  # float (K, 2) world x, y [m], K in 0, 1, 2
    kind: FrontierKind = FrontierKind.RIM


@dataclass(frozen=True)
class LocalProblem:
    """
    The local problem of one scan: where the robot may go and where the frontier lies.

    ``grid.free`` is the free configuration space of the disk robot: swept cells farther than
    ``clearance_m`` (robot radius + wall margin) from every hit and from the unknown beyond the
    range or behind the field of view, and at least the shadow clearance (by default the robot
    radius) from the shadows that walls cast inside the range. ``reachable`` is the part
    4-connected to the robot's cell (the field core's stencil). All masks have the grid's
    (rows, cols) shape.
    """

    pose: tuple[float, float, float]  # x [m], y [m], yaw [rad] of the robot at the scan
    grid: Grid
    sensed: np.ndarray  # bool: cells the beams swept, and the robot's own disk
    obstacles: np.ndarray  # bool: cells within clearance_m of a hit
    reachable: np.ndarray  # bool: free cells 4-connected to robot_cell
    hits: np.ndarray  # float (H, 2) world x, y [m] of the returns
    arcs: tuple[FrontierArc, ...]
    robot_cell: tuple[int, int]  # row, col
    sensor_range_m: float
    robot_radius_m: float
    clearance_m: float  # robot radius + wall margin [m]
    usable_radius_m: float  # radius [m] of the frontier positions, inside the free C-space
    robot_freed: bool = False  # the robot was within clearance of a wall; a channel was freed

    @property
    def robot_xy(self) -> np.ndarray:
        """Return the robot position (x, y) [m]."""
        return np.array(self.pose[:2], dtype=float)

    def is_reachable(self, points: np.ndarray) -> np.ndarray:
        """Return whether each (x, y) point lies in a reachable free cell."""
        cells = self.grid.cell_of(points)
        inside = self.grid.contains(cells)
        result = np.zeros(inside.shape, dtype=bool)
        result[inside] = self.reachable[cells[inside][..., 0], cells[inside][..., 1]]
        return result

    def line_is_reachable(self, a, b) -> bool:
        """Return whether the straight line from ``a`` to ``b`` stays in reachable cells."""
        return bool(self.is_reachable(line_samples(a, b, self.grid.resolution)).all())

    def segment_cost(self, starts, ends) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (length [m], reachable) of each straight segment from ``starts`` to ``ends``.

        The pricing :func:`ehpf_ros.learning.routes.smooth_corners` asks of a map: a segment
        costs its length and is feasible where it stays in reachable cells.
        """
        starts = np.asarray(starts, dtype=float).reshape(-1, 2)
        ends = np.asarray(ends, dtype=float).reshape(-1, 2)
        if not len(starts):
            return np.zeros(0), np.zeros(0, dtype=bool)
        # The samples of line_is_reachable for every segment, looked up in one call.
        lengths = np.linalg.norm(ends - starts, axis=1)
        counts = sample_counts(lengths, self.grid.resolution)
        first = np.concatenate([[0], np.cumsum(counts[:-1])])
        index = np.arange(counts.sum()) - np.repeat(first, counts)
        last = np.repeat(counts - 1, counts)
        # As np.linspace(0, 1, count): i * (1 / (count - 1)), the last exactly 1.
        t = np.where(index == last, 1.0, index * (1.0 / last))
        starts, ends = np.repeat(starts, counts, axis=0), np.repeat(ends, counts, axis=0)
        reachable = np.logical_and.reduceat(
            self.is_reachable(starts + t[:, None] * (ends - starts)), first)
        return lengths, reachable


def line_samples(a, b, resolution: float) -> np.ndarray:
    """Return points along the segment a-b, ``LINE_SAMPLES_PER_CELL`` per cell, both ends."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    count = int(sample_counts(np.linalg.norm(b - a), resolution))
    return a + np.linspace(0.0, 1.0, count)[:, None] * (b - a)


def sample_counts(lengths, resolution: float) -> np.ndarray:
    """Return how many points :func:`line_samples` takes along segments of ``lengths`` [m]."""
    return np.maximum(2, np.ceil(np.asarray(lengths, dtype=float) / resolution
                                 * LINE_SAMPLES_PER_CELL).astype(int) + 1)


def local_grid(centre_xy, radius_m: float, resolution: float) -> Grid:
    """Return an all-unknown grid covering the disc, its cells aligned with the world lattice."""
    pad = radius_m + GRID_PADDING_CELLS * resolution
    lo = np.floor((np.asarray(centre_xy, float) - pad) / resolution) * resolution
    hi = np.ceil((np.asarray(centre_xy, float) + pad) / resolution) * resolution
    grid = Grid.covering((lo[0], lo[1], hi[0], hi[1]), resolution)
    return grid.with_free(np.zeros(grid.shape, dtype=bool))


CELL_SAMPLES = 3  # points across a cell, each way, that NearPoints.covering judges it at


class NearPoints:
    """
    Which cells of a grid lie (centre) within some radius of a set of points.

    Exact, and cheap: a distance transform of the cells holding points settles every cell
    whose answer half a cell diagonal cannot change; only the band in between asks a k-d tree.
    Both are built once, on the first :meth:`within` that needs them, for all radii asked.
    """

    def __init__(self, grid: Grid, points: np.ndarray):
        self.grid = grid
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        self._centre_distance: np.ndarray | None = None  # [m] per cell; None: points off grid
        self._tree: cKDTree | None = None
        self._transformed = False

    def _transform(self) -> np.ndarray | None:
        if not self._transformed:
            cells = self.grid.cell_of(self.points)
            if self.grid.contains(cells).all():  # points off the grid: no transform to lean on
                holding = np.ones(self.grid.shape, dtype=bool)
                holding[cells[:, 0], cells[:, 1]] = False
                self._centre_distance = (ndimage.distance_transform_edt(holding)
                                         * self.grid.resolution)
            self._transformed = True
        return self._centre_distance

    def within(self, radius_m: float, among: np.ndarray) -> np.ndarray:
        """Return which cells of the mask ``among`` lie within ``radius_m`` [m] of a point."""
        near = np.zeros(self.grid.shape, dtype=bool)
        if len(self.points) == 0 or not among.any():
            return near
        centre_distance = self._transform()
        if centre_distance is None:
            band = among
        else:
            slack = self.grid.resolution * np.sqrt(0.5)  # a point's distance to its cell centre
            near = among & (centre_distance + slack <= radius_m)
            band = among & ~near & (centre_distance - slack <= radius_m)
        candidates = np.argwhere(band)
        if len(candidates):
            if self._tree is None:
                self._tree = cKDTree(self.points)
            distance, _ = self._tree.query(self.grid.centre_of(candidates),
                                           distance_upper_bound=radius_m)
            close = candidates[distance <= radius_m]
            near[close[:, 0], close[:, 1]] = True
        return near

    def covering(self, radius_m: float, among: np.ndarray) -> np.ndarray:
        """
        Return which cells of ``among`` lie wholly within ``radius_m`` [m] of a point.

        Judged at :data:`CELL_SAMPLES` x CELL_SAMPLES points across each cell: a cell any of
        them lies ``radius_m`` or more from every point is left out. Of :meth:`within`'s cells,
        only those whose centre is within half a cell diagonal of the radius can be.
        """
        near = self.within(radius_m, among)
        edge = near & ~self.within(radius_m - self.grid.resolution * np.sqrt(0.5), among)
        cells = np.argwhere(edge)
        if not len(cells):
            return near
        offsets = (np.arange(CELL_SAMPLES) + 0.5) / CELL_SAMPLES - 0.5
        offsets = np.stack(np.meshgrid(offsets, offsets), axis=-1).reshape(-1, 2)
        samples = (self.grid.centre_of(cells)[:, None, :]
                   + offsets[None, :, :] * self.grid.resolution)
        if self._tree is None:
            self._tree = cKDTree(self.points)
        distance, _ = self._tree.query(samples.reshape(-1, 2), distance_upper_bound=radius_m)
        partly_clear = (distance.reshape(len(cells), -1) >= radius_m).any(axis=1)
        near[cells[partly_clear, 0], cells[partly_clear, 1]] = False
        return near


def near_points(grid: Grid, points: np.ndarray, radius_m: float, among: np.ndarray) -> np.ndarray:
    """Return which cells of the mask ``among`` lie (centre) within ``radius_m`` of a point."""
    return NearPoints(grid, points).within(radius_m, among)


def distance_to_unswept(grid: Grid, sensed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return, per cell, the distance [m] to the edge of the unswept cells and the nearest one.

    The second array (2, rows, cols) holds the row and col of each cell's nearest unswept cell.
    """
    if not sensed.any():
        return np.zeros(grid.shape), np.indices(grid.shape)
    distance, nearest = ndimage.distance_transform_edt(sensed, return_indices=True)
    # The EDT measures centre to centre; the unswept cell's own edge is half a cell nearer.
    return distance * grid.resolution - grid.resolution / 2, nearest


def free_channel(free: np.ndarray, sensed: np.ndarray, robot_cell) -> np.ndarray:
    """
    Return ``free`` plus a straight channel of swept cells from the robot to the nearest free one.

    Used when the robot is itself within clearance of a wall (it brushed one): the field then
    still has a connected domain and the robot moves away from the wall first.
    """
    free = free.copy()
    candidates = np.argwhere(free)
    if len(candidates) == 0:
        free[robot_cell] = True
        return free
    nearest = candidates[np.argmin(np.sum((candidates - np.asarray(robot_cell)) ** 2, axis=1))]
    count = int(np.abs(nearest - np.asarray(robot_cell)).max()) * LINE_SAMPLES_PER_CELL + 1
    cells = np.rint(np.linspace(robot_cell, nearest, count)).astype(int)
    keep = sensed[cells[:, 0], cells[:, 1]]
    free[cells[keep, 0], cells[keep, 1]] = True
    free[robot_cell] = True
    return free


@dataclass(frozen=True)
class SensedScan:
    """
    What one scan shows, before any clearance is applied.

    The part of the local problem that does not depend on the wall margin, so that the same
    scan is posed at two margins for the cost of one sweep (:func:`sense_scan`, then
    :func:`pose_local_problem` at each margin).
    """

    pose: tuple[float, float, float]  # x [m], y [m], yaw [rad]
    angles_world: np.ndarray  # (N,) [rad]
    ranges: np.ndarray  # (N,) [m], cleaned
    sensor_range_m: float
    fov_rad: float
    robot_radius_m: float
    grid: Grid
    hits: np.ndarray  # (H, 2) [m] this scan's returns
    sensed: np.ndarray  # bool (rows, cols): swept, the robot's disk, recalled free
    near_walls: NearPoints  # this scan's returns and the recalled occupied cells
    wall: np.ndarray  # bool (rows, cols): unswept cells within WALL_CELLS of a wall
    in_view: np.ndarray  # bool (rows, cols): inside the field of view
    from_robot: np.ndarray  # (rows, cols) [m] each cell centre's distance to the robot


def build_local_problem(pose, angles_body: np.ndarray, ranges: np.ndarray,
                        sensor_range_m: float, fov_rad: float, robot_radius_m: float,
                        resolution: float = 0.05, wall_margin_m: float = WALL_MARGIN_M,
                        range_min_m: float = 0.0,
                        shadow_frontiers: bool = True,
                        shadow_clearance_m: float | None = None,
                        recall: Recall | None = None) -> LocalProblem:
    """
    Build the local problem of one scan taken at ``pose`` (x, y, yaw).

    ``ranges`` may be raw: they are cleaned here (:func:`clean_ranges`). Raises
    :class:`ScanError` for a scan with no beams or with lengths that disagree, and for a scan
    in which no beam is valid (all NaN); an all-inf scan is a fully free disc.
    ``fov_rad`` decides whether runs of free beams may wrap through the end of the scan.
    ``shadow_frontiers`` adds the :data:`FrontierKind.SHADOW` arcs (see :func:`shadow_arcs`).

    Unknown space is of two kinds. Beyond the range and behind the field of view it could hold
    anything right at its edge, so free space keeps the full clearance from it. A shadow inside
    the range begins at the wall that casts it, whose hits already keep the robot clear, so
    free space keeps only ``shadow_clearance_m`` (default: the robot radius, without the wall
    margin) from it: with the full clearance the passage beside a wall's end, which the robot
    sees only past that end, closes whenever the robot is not in it already. (The node rescans
    on the way and :meth:`ehpf_ros.planning.navigator.ScanView.blocks` catches what appears.)

    ``recall`` tells what earlier scans showed (:data:`Recall`). Where this scan could not look,
    behind a narrow sensor's field of view and beside invalid beams, the cells they saw free
    count as sensed and the cells they saw occupied as returns: a 180 degree sensor that has
    turned away from a door still knows the door. Where this scan did look, it alone counts.
    """
    scan = sense_scan(pose, angles_body, ranges, sensor_range_m, fov_rad, robot_radius_m,
                      resolution, range_min_m, recall)
    return pose_local_problem(scan, wall_margin_m, shadow_frontiers, shadow_clearance_m)


def sense_scan(pose, angles_body: np.ndarray, ranges: np.ndarray, sensor_range_m: float,
               fov_rad: float, robot_radius_m: float, resolution: float = 0.05,
               range_min_m: float = 0.0, recall: Recall | None = None) -> SensedScan:
    """Return what a scan shows (:class:`SensedScan`; :func:`build_local_problem` for the rest)."""
    angles_body, raw = check_scan(angles_body, ranges)
    ranges = clean_ranges(raw, range_min_m, sensor_range_m)
    if np.isnan(ranges).all():
        raise ScanError(f'no valid beam among the {len(ranges)} of the scan (all NaN)')
    x, y, yaw = (float(v) for v in pose)
    if not np.all(np.isfinite([x, y, yaw])):
        raise ScanError(f'the pose {pose} is not finite')
    angles_world = angles_body + yaw
    grid = local_grid((x, y), sensor_range_m, resolution)
    swept = sweep(grid, (x, y), angles_world, ranges, sensor_range_m)
    # The robot's own disk is free space: it stands there. Unknown space right next to it
    # (behind a 180 degree sensor) does not shrink the free space either, or the robot could
    # never leave the diameter edge it stands on; farther out, unknown space counts as walls.
    centres = grid.centres()
    from_robot = np.hypot(centres[..., 0] - x, centres[..., 1] - y)
    in_view = np.ones(grid.shape, dtype=bool)
    if fov_rad < FULL_CIRCLE_RAD:
        bearing = np.arctan2(centres[..., 1] - y, centres[..., 0] - x) - yaw
        bearing = np.mod(bearing + np.pi, 2.0 * np.pi) - np.pi
        in_view = np.abs(bearing) < fov_rad / 2.0
    sensed = swept.free | (from_robot <= robot_radius_m)
    walls = swept.hits
    if recall is not None:
        unseen = ~sensed & (from_robot < sensor_range_m) & (~in_view | swept.blind)
        seen_free, seen_occupied = recall(centres[unseen])
        recalled = np.zeros(grid.shape, dtype=bool)
        recalled[unseen] = seen_free
        sensed = sensed | recalled
        walls = np.vstack([walls, centres[unseen][seen_occupied]])
    near_walls = NearPoints(grid, walls)
    # Unswept cells right at a hit are the wall itself, which the exact hit distance already
    # keeps the robot clear of; only the rest of the unknown shrinks the free space (else the
    # half cell the grid loses there closes gaps that the disk fits through).
    wall = near_walls.within(WALL_CELLS * resolution, among=~sensed)
    return SensedScan(pose=(x, y, yaw), angles_world=angles_world, ranges=ranges,
                      sensor_range_m=float(sensor_range_m), fov_rad=float(fov_rad),
                      robot_radius_m=float(robot_radius_m), grid=grid, hits=swept.hits,
                      sensed=sensed, near_walls=near_walls, wall=wall, in_view=in_view,
                      from_robot=from_robot)


def pose_local_problem(scan: SensedScan, wall_margin_m: float = WALL_MARGIN_M,
                       shadow_frontiers: bool = True,
                       shadow_clearance_m: float | None = None,
                       partial_cells: bool = False) -> LocalProblem:
    """
    Return the local problem of a sensed scan at a wall margin (:func:`build_local_problem`).

    ``partial_cells``: a cell is kept from the walls only where all of it lies within the
    clearance (:meth:`NearPoints.covering`), not where its centre does, wherever the beams lie
    closer together than a third of a cell. A gap that leaves a band of clearance narrower than
    a cell may hold no cell centre and look shut; judged across the cells, it shows wherever the
    band is wider than a third of a cell, and a gap without such a band never does. For the
    narrow ways at the hard margin, the least clearance there is.
    """
    grid, sensed, from_robot = scan.grid, scan.sensed, scan.from_robot
    resolution, robot_radius_m, sensor_range_m = grid.resolution, scan.robot_radius_m, \
        scan.sensor_range_m
    clearance = robot_radius_m + wall_margin_m
    if partial_cells:
        # Only where the beams lie closer together than the points a cell is judged at: farther
        # off, a wall's edge may lie up to a beam's spacing beyond its last return, and a gap
        # judged across cells would look wider than it is.
        _, spacing = typical_increment(np.sort(np.mod(scan.angles_world, 2.0 * np.pi)))
        dense = from_robot <= resolution / (CELL_SAMPLES * max(spacing, 1e-9))
        obstacles = (scan.near_walls.within(clearance, among=sensed & ~dense)
                     | scan.near_walls.covering(clearance, among=sensed & dense))
    else:
        obstacles = scan.near_walls.within(clearance, among=sensed)
    unknown = ~sensed & ~scan.wall & (from_robot > robot_radius_m + clearance)
    shadow = unknown & (from_robot < sensor_range_m - resolution) & scan.in_view
    beyond_distance, _ = distance_to_unswept(grid, ~(unknown & ~shadow))
    shadow_distance, nearest_shadow = distance_to_unswept(grid, ~shadow)
    if shadow_clearance_m is None:
        shadow_clearance_m = SHADOW_CLEARANCE * robot_radius_m
    free = (sensed & ~obstacles & (beyond_distance >= clearance)
            & (shadow_distance >= shadow_clearance_m))
    x, y, yaw = scan.pose
    robot_cell = tuple(int(v) for v in grid.cell_of(np.array([x, y])))
    robot_freed = not free[robot_cell]
    if robot_freed:
        free = free_channel(free, sensed, robot_cell)
    labels, _ = ndimage.label(free)
    reachable = labels == labels[robot_cell]
    usable_radius = sensor_range_m - clearance - USABLE_INSET_CELLS * resolution
    problem = LocalProblem(
        pose=(x, y, yaw), grid=grid.with_free(free), sensed=sensed, obstacles=obstacles,
        reachable=reachable, hits=scan.hits, arcs=(), robot_cell=robot_cell,
        sensor_range_m=sensor_range_m, robot_radius_m=robot_radius_m, clearance_m=clearance,
        usable_radius_m=usable_radius, robot_freed=robot_freed)
    arcs = frontier_arcs(problem, scan.angles_world, scan.ranges,
                         full_circle=scan.fov_rad >= FULL_CIRCLE_RAD)
    if shadow_frontiers:
        arcs += shadow_arcs(problem, shadow_distance, nearest_shadow, shadow_clearance_m)
    return replace(problem, arcs=tuple(arcs))


FULL_CIRCLE_RAD = 2.0 * np.pi * (1.0 - 1e-6)  # a field of view this wide wraps around


def frontier_arcs(problem: LocalProblem, angles_world: np.ndarray, ranges: np.ndarray,
                  full_circle: bool) -> list[FrontierArc]:
    """
    Return the free arcs of the frontier that have at least one usable position.

    A bridged run of invalid beams (:func:`bridge_invalid`) between two beams without a return
    belongs to the arc; one beside a return ends it, with that return as the obstacle end.
    """
    bridged, source = bridge_invalid(angles_world, ranges)
    order = np.argsort(np.mod(angles_world - angles_world[0], 2.0 * np.pi), kind='stable')
    a = angles_world[order]
    r = bridged[order]
    # The obstacle end beside a bridged beam is the return it was bridged from.
    end_of = source[order]
    end_r = np.where(end_of >= 0, ranges[np.maximum(end_of, 0)], np.nan)
    end_a = np.where(end_of >= 0, angles_world[np.maximum(end_of, 0)], a)
    with np.errstate(invalid='ignore'):  # inf * cos(pi / 2) = NaN: only finite ones are read
        hit_xy = np.stack([problem.pose[0] + end_r * np.cos(end_a),
                           problem.pose[1] + end_r * np.sin(end_a)], -1)
    n = len(r)
    arcs = []
    for first, last in beam_runs(np.isposinf(r), wraps=full_circle):
        run = np.arange(first, last + 1 if last >= first else last + 1 + n) % n
        angles = np.unwrap(a[run])
        if len(run) == n:
            ends = np.zeros((0, 2))
        else:
            neighbours = [(first - 1) % n, (last + 1) % n] if full_circle else \
                [i for i in (first - 1, last + 1) if 0 <= i < n]
            ends = hit_xy[[i for i in neighbours if np.isfinite(end_r[i])]]
        points = problem.robot_xy + problem.usable_radius_m * np.stack(
            [np.cos(angles), np.sin(angles)], axis=-1)
        points = points[problem.is_reachable(points)]
        if len(points):
            arcs.append(FrontierArc(points=points, beams=(int(order[first]), int(order[last])),
                                    obstacle_ends=ends.reshape(-1, 2)))
    return arcs


SHADOW_MIN_CELLS = 3  # smaller shadow frontiers are noise between sparse beams
SHADOW_HIT_GAP_CELLS = 2  # a shadow frontier cell is this much farther than clearance from hits
SHADOW_MIN_RADIUS = 0.4  # of the usable radius: nearer shadows give too short a step


def shadow_arcs(problem: LocalProblem, shadow_distance: np.ndarray, nearest_shadow: np.ndarray,
                shadow_clearance_m: float) -> list[FrontierArc]:
    """
    Return the frontier arcs that face a shadow: unknown space inside the range.

    The paper's free arcs lie on the rim of the sensed disc, so a gap whose far side a wall
    closes within the range (a door seen at an angle, the passage between a wall's end and the
    outer wall) offers no frontier until the robot stands in it. A shadow arc is a connected
    set of reachable cells on the edge of the free C-space that faces shadow (within a cell and
    a half of ``shadow_clearance_m`` from it), clearly farther than the clearance from every
    hit (so not merely the inflated face of a wall), and facing shadow cells that are
    themselves farther than the clearance from every hit. Its obstacle end is the hit nearest
    to it, the edge that casts the shadow. ``shadow_distance`` and ``nearest_shadow`` are
    :func:`distance_to_unswept` of the shadow cells.
    """
    grid = problem.grid
    res = grid.resolution
    offset = grid.centres() - problem.robot_xy
    radius = np.hypot(offset[..., 0], offset[..., 1])
    near_edge = problem.reachable & (shadow_distance < shadow_clearance_m + 1.5 * res)
    near_edge &= (radius >= SHADOW_MIN_RADIUS * problem.usable_radius_m)
    unknown_xy = grid.centre_of(np.moveaxis(nearest_shadow, 0, -1))
    if not near_edge.any() or len(problem.hits) == 0:
        return []
    cells = np.argwhere(near_edge)
    gap = problem.clearance_m + SHADOW_HIT_GAP_CELLS * res
    hit_tree = cKDTree(problem.hits)
    d, _ = hit_tree.query(grid.centre_of(cells))
    # The unknown cell faced must itself lie away from the hits: the slivers that the wedges
    # leave unswept along a wall seen at a grazing angle are wall, not shadow.
    d_unknown, _ = hit_tree.query(unknown_xy[cells[:, 0], cells[:, 1]])
    keep = (d > gap) & (d_unknown > problem.clearance_m)
    frontier = np.zeros(grid.shape, dtype=bool)
    frontier[cells[keep, 0], cells[keep, 1]] = True
    labels, count = ndimage.label(frontier, structure=np.ones((3, 3)))
    arcs = []
    for label in range(1, count + 1):
        members = np.argwhere(labels == label)
        if len(members) < SHADOW_MIN_CELLS:
            continue
        points = order_by_bearing(grid.centre_of(members), problem.robot_xy)
        member_d, member_hit = hit_tree.query(points)
        ends = problem.hits[member_hit[np.argmin(member_d)]][None, :]
        arcs.append(FrontierArc(points=points, beams=(-1, -1), obstacle_ends=ends,
                                kind=FrontierKind.SHADOW))
    return arcs


def order_by_bearing(points: np.ndarray, centre) -> np.ndarray:
    """Return the points sorted by bearing around ``centre``, starting after the widest gap."""
    angles = np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0])
    order = np.argsort(angles)
    gaps = np.mod(np.diff(np.append(angles[order], angles[order[0]])), 2.0 * np.pi)
    return points[np.roll(order, -(int(np.argmax(gaps)) + 1))]
