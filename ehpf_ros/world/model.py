"""
World files: load a YAML world by name or path, validate it, and hold it immutably.

A world file (``config/worlds/*.yaml``) gives, in metres and degrees::

    name: two_walls
    bounds: [xmin, ymin, xmax, ymax]     # outer walls lie on the border
    wall_thickness: 0.1
    walls: [[x1, y1, x2, y2], ...]       # interior wall centre lines
    robot: {radius: 0.2}
    start: [x, y, yaw_deg]
    goal: [x, y]
    sensor: {range: 1.5, fov_deg: 360, beams: 360}
    rooms: [{name: kitchen, rect: [xmin, ymin, xmax, ymax]}]   # optional, for reports
    circles: [[x, y, r], ...]            # optional round posts: centre and radius
    map: maps/office.yaml                # optional map_server map, relative to this file
    moving: [...]; doors: [...]; attempt_walls: [...]   # optional: see ehpf_ros.world.changes

A ``map`` adds a wall for every strip of its occupied cells (:mod:`ehpf_ros.world.occupancy_map`),
half a cell wide on either side of its centre line; with a map, ``bounds`` default to the map's
area, ``wall_thickness`` (of the outer walls and of ``walls``) to its resolution and ``walls`` to
none. Every wall is a capsule: a centre line and a half-width, with round ends; a circle is one
whose two ends coincide. :meth:`World.segments` and :meth:`World.half_widths` list them all, in
one order, for every consumer. They are the walls that never change; what moves, opens or
comes and goes between attempts is the world's :class:`~ehpf_ros.world.changes.Changes`.

In the :class:`World` every angle is in radians (REP 103).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ehpf_ros.world.changes import CHANGE_KEYS, Changes, parse_changes
from ehpf_ros.world.occupancy_map import load_occupancy_map, MapError, wall_strips

PACKAGE = 'ehpf_ros'
WORLD_SUFFIX = '.yaml'
REQUIRED_KEYS = ('name', 'bounds', 'wall_thickness', 'walls', 'robot', 'start', 'goal', 'sensor')
OPTIONAL_KEYS = ('rooms', 'circles', 'map') + CHANGE_KEYS
MAP_DEFAULTED_KEYS = ('bounds', 'wall_thickness', 'walls')  # a map world may leave them out
# Limits beyond which no node can hold the world: the planner's and the optimiser's maps cover
# the bounds at 5 cm (2000 x 2000 cells at most), a local field covers the sensor's disk, and
# the simulated lidar casts every beam against every wall.
MAX_WORLD_SIDE_M = 100.0  # [m] largest side of the bounds
MAX_SENSOR_RANGE_M = 30.0  # [m] largest sensor range (a local field of 1200 x 1200 cells)
MAX_BEAMS = 100_000  # most beams of a sensor
# [m] smallest robot radius, wall thickness, wall length and sensor range: below it the physics
# has a robot without moment of inertia, and nothing is larger than rounding.
MIN_SIZE_M = 1e-3


class WorldError(ValueError):
    """A world file that cannot be found or is invalid; the message names file, key, problem."""


@dataclass(frozen=True)
class Sensor:
    """A planar range sensor centred on the robot, its field of view centred on the heading."""

    range_m: float
    fov_rad: float
    beams: int

    @property
    def full_circle(self) -> bool:
        """Whether the field of view is the whole circle."""
        return math.isclose(self.fov_rad, 2.0 * math.pi)

    @property
    def increment_rad(self) -> float:
        """Return the angle [rad] between adjacent beams, as the simulated lidar lays them."""
        gaps = self.beams if self.full_circle else self.beams - 1
        return self.fov_rad / gaps if gaps > 0 else 0.0

    def swept_range_m(self, robot_radius_m: float) -> float:
        """
        Return the range [m] out to which a scan shows the space between its beams.

        A scan's sweep takes the wedge between two adjacent beams as free out to the shorter
        of them (:func:`ehpf_ros.world.scan.sweep`): sound while the gap between the beams is
        narrower than what could stand in it unseen. Out to where that gap is the robot's
        diameter a post missed between two beams is seen by a scan closer to it before the
        robot gets there; farther out, sparse beams (24 of them, 15 degrees apart, give
        1.5 m round a 0.2 m robot) miss whole posts, and the robot planned through them
        on every scan. A lidar of a degree or finer sweeps 11 m or more round a robot of
        0.1 m or larger.
        """
        if self.increment_rad <= 0.0:  # one beam, or all in one direction: no wedge at all
            return self.range_m
        return min(self.range_m, 2.0 * robot_radius_m / self.increment_rad)

    def swept(self, robot_radius_m: float) -> Sensor:
        """Return this sensor with the range its beams sweep (:meth:`swept_range_m`)."""
        return dataclasses.replace(self, range_m=self.swept_range_m(robot_radius_m))


@dataclass(frozen=True)
class Room:
    """A named axis-aligned area of a world, used for labels in reports."""

    name: str
    rect: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax [m]


@dataclass(frozen=True)
class World:
    """A validated world: bounds, walls, the disk robot, start, goal and sensor."""

    name: str
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax [m]
    wall_thickness_m: float
    walls: tuple[tuple[float, float, float, float], ...]  # interior centre lines [m]
    robot_radius_m: float
    start: tuple[float, float, float]  # x [m], y [m], yaw [rad]
    goal: tuple[float, float]  # x [m], y [m]
    sensor: Sensor
    rooms: tuple[Room, ...] = ()
    source: str = ''  # the file it was loaded from
    circles: tuple[tuple[float, float, float], ...] = ()  # posts: x, y, radius [m]
    map_walls: tuple[tuple[float, float, float, float], ...] = ()  # map cell strips [m]
    map_half_width_m: float = 0.0  # [m] half-width of the map's walls (half a cell)
    map_file: str = ''  # the map YAML the map walls came from
    changes: Changes = Changes()  # moving discs, doors, attempt walls (none: a static world)

    def bound_segments(self) -> np.ndarray:
        """Return the four outer walls as an (4, 4) array of x1, y1, x2, y2 [m]."""
        return bound_segments(self.bounds)

    def segments(self, include_bounds: bool = True) -> np.ndarray:
        """
        Return every wall centre line as an (N, 4) array of x1, y1, x2, y2 [m].

        In order: ``walls``, the map's walls, the circles (both ends at the centre), and with
        ``include_bounds`` the four outer walls; :meth:`half_widths` follows the same order.
        """
        centres = np.array(self.circles, dtype=float).reshape(-1, 3)[:, :2]
        parts = [np.array(self.walls, dtype=float).reshape(-1, 4),
                 np.array(self.map_walls, dtype=float).reshape(-1, 4),
                 np.hstack([centres, centres])]
        if include_bounds:
            parts.append(self.bound_segments())
        return np.vstack(parts)

    def half_widths(self, include_bounds: bool = True) -> np.ndarray:
        """Return the half-width [m] of each wall of :meth:`segments`: its capsule's radius."""
        half = self.wall_thickness_m / 2
        parts = [np.full(len(self.walls), half),
                 np.full(len(self.map_walls), self.map_half_width_m),
                 np.array(self.circles, dtype=float).reshape(-1, 3)[:, 2]]
        if include_bounds:
            parts.append(np.full(4, half))
        return np.concatenate(parts)

    def layout(self, attempt: int) -> World:
        """
        Return the world as it stands still in an attempt: its attempt walls, doors open, no discs.

        The walls that never change keep their order; the attempt walls standing in ``attempt``
        follow them in ``walls``. A static world is its own layout.
        """
        if not self.changes:
            return self
        standing = tuple(wall.wall for wall in self.changes.attempt_walls
                         if wall.present(attempt))
        return dataclasses.replace(self, walls=self.walls + standing, changes=Changes())

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Return the distance [m] from each point to the nearest wall surface."""
        return (point_segment_distance(np.asarray(points, float).reshape(-1, 2), self.segments())
                - self.half_widths()).min(axis=1)


def bound_segments(bounds) -> np.ndarray:
    """Return the outer walls on bounds (xmin, ymin, xmax, ymax) as (4, 4) x1, y1, x2, y2 [m]."""
    x0, y0, x1, y1 = bounds
    return np.array([[x0, y0, x1, y0], [x1, y0, x1, y1],
                     [x1, y1, x0, y1], [x0, y1, x0, y0]], dtype=float)


def wrap_angle(angle: float) -> float:
    """Return the angle [rad] wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Return the (P, S) Euclidean distances from P points to S segments x1, y1, x2, y2."""
    p = np.asarray(points, float)[:, None, :]
    a = np.asarray(segments, float)[None, :, :2]
    b = np.asarray(segments, float)[None, :, 2:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=-1), np.finfo(float).tiny)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def path_length(points: np.ndarray) -> float:
    """Return the length [m] of an (N, 2) polyline (0 for fewer than two points)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def worlds_dir() -> Path:
    """Return the folder of the shipped worlds: installed share folder, else source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory(PACKAGE)) / 'config' / 'worlds'
        if installed.is_dir():
            return installed
    except (ImportError, LookupError, OSError):
        # No ament index (a venv), or this package is not in it: use the source tree.
        pass
    return Path(__file__).resolve().parents[2] / 'config' / 'worlds'


def available_worlds() -> list[str]:
    """Return the names of the shipped worlds."""
    return sorted(p.stem for p in worlds_dir().glob('*' + WORLD_SUFFIX))


def resolve_world_path(name_or_path: str | Path) -> Path:
    """Return the file of a world given by name (shipped world) or by path."""
    candidate = Path(name_or_path).expanduser()
    shipped = worlds_dir() / (str(name_or_path) + WORLD_SUFFIX)
    for path in (candidate, shipped):
        try:
            if path.is_file():
                return path
        except OSError:  # a name the file system cannot even look up (too long, say)
            continue
    raise WorldError(f"world '{name_or_path}': no such file, and not one of the shipped worlds "
                     f"{available_worlds()} in {worlds_dir()}")


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world by name (under config/worlds/) or by path."""
    path = resolve_world_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise WorldError(f'{path}: cannot read YAML: {error}') from error
    return parse_world(data, source=str(path), folder=path.parent)


def parse_world(data: Any, source: str = '<memory>', folder: str | Path = '.') -> World:
    """
    Validate the mapping of a world file and build the :class:`World`.

    A relative ``map`` path is taken from ``folder`` (the world file's, when loaded from one).
    """
    check = _Checker(source)
    if not isinstance(data, dict):
        raise WorldError(f'{source}: a world file must be a mapping, got {type(data).__name__}')
    has_map = data.get('map') is not None
    missing = [k for k in REQUIRED_KEYS if k not in data
               and not (has_map and k in MAP_DEFAULTED_KEYS)]
    if missing:
        raise WorldError(f"{source}: missing key(s) {missing}")
    unknown = sorted(set(data) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise WorldError(f'{source}: unknown key(s) {unknown}')

    name = data['name']
    if not isinstance(name, str) or not name:
        check.fail('name', 'must be a non-empty string')
    occupancy = _read_map(check, data['map'], Path(folder)) if has_map else None
    if occupancy is not None:
        corners = occupancy.corners()
        data = {'bounds': [*corners.min(axis=0).tolist(), *corners.max(axis=0).tolist()],
                'wall_thickness': occupancy.resolution_m, 'walls': [], **data}
    xmin, ymin, xmax, ymax = check.numbers('bounds', data['bounds'], 4)
    if not (xmax > xmin and ymax > ymin):
        check.fail('bounds', f'need xmin < xmax and ymin < ymax, got {data["bounds"]}')
    if not (xmax - xmin <= MAX_WORLD_SIDE_M and ymax - ymin <= MAX_WORLD_SIDE_M):
        check.fail('bounds', f'span {xmax - xmin:g} m x {ymax - ymin:g} m: at most '
                   f'{MAX_WORLD_SIDE_M:g} m a side')
    thickness = check.size('wall_thickness', data['wall_thickness'])
    if not isinstance(data['walls'], list):
        check.fail('walls', 'must be a list of [x1, y1, x2, y2]')
    walls = []
    for i, wall in enumerate(data['walls']):
        x1, y1, x2, y2 = check.numbers(f'walls[{i}]', wall, 4)
        if math.hypot(x2 - x1, y2 - y1) <= 0.0:
            check.fail(f'walls[{i}]', 'has zero length')
        if math.hypot(x2 - x1, y2 - y1) < MIN_SIZE_M:
            check.fail(f'walls[{i}]', f'is shorter than {MIN_SIZE_M:g} m')
        if not (xmin <= min(x1, x2) and max(x1, x2) <= xmax
                and ymin <= min(y1, y2) and max(y1, y2) <= ymax):
            check.fail(f'walls[{i}]', f'{[x1, y1, x2, y2]} leaves the bounds '
                       f'{(xmin, ymin, xmax, ymax)}')
        walls.append((x1, y1, x2, y2))
    robot = check.mapping('robot', data['robot'], ('radius',))
    radius = check.size('robot.radius', robot['radius'])
    sx, sy, syaw_deg = check.numbers('start', data['start'], 3)
    gx, gy = check.numbers('goal', data['goal'], 2)
    sensor = check.mapping('sensor', data['sensor'], ('range', 'fov_deg', 'beams'))
    sensor_range = check.size('sensor.range', sensor['range'])
    if sensor_range > MAX_SENSOR_RANGE_M:
        check.fail('sensor.range', f'must be at most {MAX_SENSOR_RANGE_M:g} m, got '
                   f'{sensor_range:g}')
    fov_deg = check.positive('sensor.fov_deg', sensor['fov_deg'])
    if fov_deg > 360.0:
        check.fail('sensor.fov_deg', f'must be at most 360, got {fov_deg}')
    beams = sensor['beams']
    if isinstance(beams, bool) or not isinstance(beams, int) or not 2 <= beams <= MAX_BEAMS:
        check.fail('sensor.beams', f'must be an integer from 2 to {MAX_BEAMS}, got {beams!r}')
    rooms = []
    if not isinstance(data.get('rooms') or [], list):
        check.fail('rooms', f"must be a list of {{name, rect}}, got {data['rooms']!r}")
    for i, room in enumerate(data.get('rooms') or []):
        room = check.mapping(f'rooms[{i}]', room, ('name', 'rect'))
        rooms.append(Room(str(room['name']), check.numbers(f'rooms[{i}].rect', room['rect'], 4)))
    bounds = (xmin, ymin, xmax, ymax)
    circles = _circles(check, data.get('circles'), bounds)
    map_walls, map_half_width = np.zeros((0, 4)), 0.0
    if occupancy is not None:
        map_walls, map_half_width = wall_strips(occupancy)
        ends = map_walls.reshape(-1, 2)
        outside = ~_inside(ends, bounds)
        if np.any(outside):
            x, y = ends[np.argmax(outside)]
            check.fail('map', f'has occupied cells outside the bounds {bounds}, one at '
                       f'({x:.3f}, {y:.3f})')

    world = World(name=name, bounds=bounds, wall_thickness_m=thickness,
                  walls=tuple(walls), robot_radius_m=radius,
                  start=(sx, sy, math.radians(syaw_deg)), goal=(gx, gy),
                  sensor=Sensor(sensor_range, math.radians(fov_deg), beams),
                  rooms=tuple(rooms), source=source, circles=circles,
                  map_walls=tuple(map(tuple, map_walls.tolist())),
                  map_half_width_m=map_half_width,
                  map_file=occupancy.source if occupancy is not None else '',
                  changes=parse_changes(check, data, bounds))
    changing = world.changes.all_walls()
    for key, (x, y) in (('start', (sx, sy)), ('goal', (gx, gy))):
        if not (xmin < x < xmax and ymin < y < ymax):
            check.fail(key, f'({x}, {y}) lies outside the bounds {world.bounds}')
        clearance = float(world.clearance(np.array([x, y]))[0])
        if not clearance >= radius:
            check.fail(key, f'({x}, {y}) is {clearance:.3f} m from a wall surface, closer '
                       f'than the robot radius {radius} m')
        if len(changing):
            clearance = float(point_segment_distance(np.array([[x, y]]), changing).min()
                              - thickness / 2)
            if not clearance >= radius:
                check.fail(key, f'({x}, {y}) is {clearance:.3f} m from a door or attempt wall, '
                           f'closer than the robot radius {radius} m')
    discs = world.changes.discs_at(0.0)
    for i, (x, y, r) in enumerate(discs):
        if math.hypot(x - sx, y - sy) < r + radius:
            check.fail(f'moving[{i}]', f'starts at ({x:g}, {y:g}), on the robot at the start')
    return world


def _read_map(check: _Checker, value: Any, folder: Path):
    """Return the occupancy map a world's ``map`` names, or fail naming the key."""
    if not isinstance(value, str) or not value:
        check.fail('map', f'must be the path of a map_server map YAML, got {value!r}')
    path = folder / Path(value).expanduser()
    try:
        return load_occupancy_map(path)
    except MapError as error:
        check.fail('map', f'{value!r}: {error}')


def _circles(check: _Checker, value: Any, bounds) -> tuple[tuple[float, float, float], ...]:
    """Return a world's ``circles`` as (x, y, radius) tuples, or fail naming the entry."""
    if value is None:
        return ()
    if not isinstance(value, list):
        check.fail('circles', f'must be a list of [x, y, r], got {value!r}')
    circles = []
    for i, circle in enumerate(value):
        x, y, r = check.numbers(f'circles[{i}]', circle, 3)
        check.size(f'circles[{i}] radius', r)
        if not _inside(np.array([[x, y]]), bounds)[0]:
            check.fail(f'circles[{i}]', f'centre ({x}, {y}) leaves the bounds {bounds}')
        circles.append((x, y, r))
    return tuple(circles)


def _inside(points: np.ndarray, bounds) -> np.ndarray:
    xmin, ymin, xmax, ymax = bounds
    return ((points[:, 0] >= xmin) & (points[:, 0] <= xmax)
            & (points[:, 1] >= ymin) & (points[:, 1] <= ymax))


class _Checker:
    """Type and range checks that raise :class:`WorldError` naming the file and the key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str):
        raise WorldError(f"{self.source}: key '{key}' {problem}")

    def number(self, key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f'must be a number, got {value!r}')
        if not math.isfinite(value):
            self.fail(key, f'must be finite, got {value!r}')
        return float(value)

    def numbers(self, key: str, value: Any, count: int) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != count:
            self.fail(key, f'must be a list of {count} numbers, got {value!r}')
        return tuple(self.number(key, v) for v in value)

    def positive(self, key: str, value: Any) -> float:
        number = self.number(key, value)
        if number <= 0.0:
            self.fail(key, f'must be positive, got {number}')
        return number

    def size(self, key: str, value: Any) -> float:
        number = self.positive(key, value)
        if number < MIN_SIZE_M:
            self.fail(key, f'must be at least {MIN_SIZE_M:g} m, got {number:g}')
        return number

    def mapping(self, key: str, value: Any, required: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            self.fail(key, f'must be a mapping with {list(required)}, got {value!r}')
        missing = [k for k in required if k not in value]
        if missing:
            self.fail(key, f'is missing {missing}')
        return value
