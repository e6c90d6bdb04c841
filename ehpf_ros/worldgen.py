"""
Seeded random worlds for evaluation beyond the two scenarios of the paper.

Every world is drawn as the mapping of a world file and passed through
:func:`ehpf_ros.world.parse_world`, so it obeys the same validation as the shipped worlds. A draw
whose goal the disk robot cannot reach (:func:`ehpf_ros.shortest_path.shortest_path`), or whose
start or goal sits too near a wall, is thrown away and drawn again from the next sub-seed, so that
``random_world(seed, kind)`` is a pure function of its arguments.

Kinds (all in a 10 m x 10 m box, start and goal on opposite sides):

``clutter``
    random wall segments, at least one across the line of sight;
``trap``
    a U-shaped cul-de-sac on the line of sight, its opening facing the start: the classic
    local minimum of potential fields;
``gaps``
    a wall across the whole map with one or two narrow gaps (at least 2 r + t + 0.15 m between
    the wall ends), none of them on the line of sight;
``rooms``
    a 2 x 2 or 3 x 3 grid of labelled rooms joined by doors, from one corner room to the other.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from ehpf_ros.shortest_path import NoPathError, shortest_path
from ehpf_ros.world import parse_world, point_segment_distance, World, WorldError

KINDS = ('clutter', 'trap', 'gaps', 'rooms')
SIZE_M = 10.0  # [m] side of the square map
WALL_THICKNESS_M = 0.1  # [m]
ROBOT_RADIUS_M = 0.2  # [m]
DEFAULT_SENSOR = {'range': 1.5, 'fov_deg': 360, 'beams': 360}  # like two_walls
GAP_MARGIN_M = 0.15  # [m] a gap is at least 2 r + t + this between the wall ends
MIN_GAP_M = 2 * ROBOT_RADIUS_M + WALL_THICKNESS_M + GAP_MARGIN_M  # [m]
POSE_MARGIN_M = 0.35  # [m] start and goal keep this much beyond the radius from every wall
DOOR_WIDTH_M = (0.8, 1.1)  # [m] range of door widths (centre line ends)
MAX_DRAWS = 100  # sub-seeds tried before giving up
SUITE_STRIDE = 1000  # seeds of suite `s` are s * SUITE_STRIDE + i
DECIMALS = 3  # coordinates are rounded to millimetres, so that files read well


class _Redraw(Exception):
    """A drawer found no acceptable layout with this generator; try the next sub-seed."""


def random_world(seed: int, kind: str = 'clutter', sensor: dict | None = None) -> World:
    """
    Return a seeded random world of the given kind that the disk robot can solve.

    ``sensor`` is a world-file sensor mapping (range, fov_deg, beams); two_walls' by default.
    The same (seed, kind, sensor) always gives the same world.
    """
    if kind not in _DRAWERS:
        raise ValueError(f'unknown world kind {kind!r}; choose one of {list(KINDS)}')
    for draw in range(MAX_DRAWS):
        rng = np.random.default_rng([seed, KINDS.index(kind), draw])
        try:
            drawn = _DRAWERS[kind](rng)
        except _Redraw:
            continue
        data = _rounded({'name': f'{kind}_{seed}', 'bounds': [0.0, 0.0, SIZE_M, SIZE_M],
                         'wall_thickness': WALL_THICKNESS_M, 'walls': drawn['walls'],
                         'robot': {'radius': ROBOT_RADIUS_M},
                         'start': drawn['start'], 'goal': drawn['goal'],
                         'sensor': dict(sensor if sensor is not None else DEFAULT_SENSOR)})
        if 'rooms' in drawn:
            data['rooms'] = _rounded(drawn['rooms'])
        try:
            world = parse_world(data, source=f'<worldgen {kind} seed {seed} draw {draw}>')
        except WorldError:
            continue
        poses = np.array([world.start[:2], world.goal])
        if world.clearance(poses).min() < world.robot_radius_m + POSE_MARGIN_M:
            continue
        try:
            shortest_path(world)
        except NoPathError:
            continue
        return world
    raise RuntimeError(f'no solvable {kind} world in {MAX_DRAWS} draws from seed {seed}')


def evaluation_suite(n: int, seed: int = 0, kinds: tuple[str, ...] = KINDS,
                     sensor: dict | None = None) -> list[World]:
    """Return ``n`` random worlds cycling through ``kinds``, world i from seed·1000 + i."""
    if n > SUITE_STRIDE:
        raise ValueError(f'a suite holds at most {SUITE_STRIDE} worlds, asked for {n}')
    return [random_world(seed * SUITE_STRIDE + i, kinds[i % len(kinds)], sensor)
            for i in range(n)]


def world_to_dict(world: World) -> dict:
    """Return the world-file mapping of a world (degrees, plain lists), as parse_world reads it."""
    data = {
        'name': world.name,
        'bounds': list(world.bounds),
        'wall_thickness': world.wall_thickness_m,
        'walls': [list(wall) for wall in world.walls],
        'robot': {'radius': world.robot_radius_m},
        'start': [world.start[0], world.start[1], _exact_degrees(world.start[2])],
        'goal': list(world.goal),
        'sensor': {'range': world.sensor.range_m,
                   'fov_deg': _exact_degrees(world.sensor.fov_rad),
                   'beams': world.sensor.beams},
    }
    if world.rooms:
        data['rooms'] = [{'name': room.name, 'rect': list(room.rect)} for room in world.rooms]
    return data


def write_world(world: World, path: str | Path) -> Path:
    """Write a world as a YAML world file that load_world reads back equal (but for source)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(world_to_dict(world), sort_keys=False, default_flow_style=None)
    path.write_text(f'# A random world from ehpf_ros.worldgen, {world.source}\n' + text)
    return path


def _exact_degrees(angle_rad: float) -> float:
    """Return a short degree value whose math.radians is exactly ``angle_rad``."""
    degrees = math.degrees(angle_rad)
    for decimals in range(0, 16):
        candidate = round(degrees, decimals)
        if math.radians(candidate) == angle_rad:
            return candidate
    return degrees


def _rounded(value):
    """Round every float in a nested world mapping to DECIMALS."""
    if isinstance(value, dict):
        return {key: _rounded(v) for key, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return round(float(value), DECIMALS)
    if isinstance(value, np.integer):
        return int(value)
    return value


def _opposite_poses(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Return a start near a random corner and a goal near the opposite corner."""
    corner = rng.integers(0, 4)
    low = rng.uniform(0.8, 2.2, 2)
    high = SIZE_M - rng.uniform(0.8, 2.2, 2)
    start = np.array([low[0], low[1]])
    goal = np.array([high[0], high[1]])
    flip = np.array([corner & 1, corner >> 1], dtype=bool)
    start[flip], goal[flip] = goal[flip], start[flip]
    return start, goal


def _pose_entries(rng: np.random.Generator, start: np.ndarray, goal: np.ndarray,
                  heading_noise_deg: float = 60.0) -> dict:
    """Return start [x, y, yaw_deg] (roughly towards the goal) and goal [x, y] entries."""
    towards = math.degrees(math.atan2(goal[1] - start[1], goal[0] - start[0]))
    yaw = int(round(towards + rng.uniform(-heading_noise_deg, heading_noise_deg)))
    yaw = (yaw + 180) % 360 - 180
    return {'start': [float(start[0]), float(start[1]), float(yaw)],
            'goal': [float(goal[0]), float(goal[1])]}


def _far_from(points: np.ndarray, wall: np.ndarray, distance_m: float) -> bool:
    """Return whether a wall centre line stays farther than ``distance_m`` from every point."""
    return bool(point_segment_distance(points, wall[None, :]).min() > distance_m)


def _random_segment(rng: np.random.Generator, length_m: tuple[float, float]) -> np.ndarray:
    """Return a random wall centre line x1, y1, x2, y2 inside the map."""
    centre = rng.uniform(1.0, SIZE_M - 1.0, 2)
    length = rng.uniform(*length_m)
    angle = rng.uniform(0.0, math.pi)
    half = 0.5 * length * np.array([math.cos(angle), math.sin(angle)])
    return np.clip(np.concatenate([centre - half, centre + half]), 0.3, SIZE_M - 0.3)


def _crosses(a: np.ndarray, b: np.ndarray) -> bool:
    """Return whether two segments x1, y1, x2, y2 properly cross."""
    def side(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    p1, p2, q1, q2 = a[:2], a[2:], b[:2], b[2:]
    return (side(q1, q2, p1) * side(q1, q2, p2) < 0) and (side(p1, p2, q1) * side(p1, p2, q2) < 0)


def _clutter_walls(rng: np.random.Generator, count: int, poses: np.ndarray,
                   length_m: tuple[float, float] = (1.0, 3.0),
                   keep_out: list[np.ndarray] = ()) -> list[np.ndarray]:
    """Return ``count`` random walls clear of the poses and not crossing ``keep_out`` walls."""
    walls = []
    keep_clear = ROBOT_RADIUS_M + WALL_THICKNESS_M / 2 + POSE_MARGIN_M + 0.3  # [m]
    for _ in range(20 * count):
        if len(walls) == count:
            break
        wall = _random_segment(rng, length_m)
        if _far_from(poses, wall, keep_clear) and not any(_crosses(wall, w) for w in keep_out):
            walls.append(wall)
    return walls


def _draw_clutter(rng: np.random.Generator) -> dict:
    """Draw random walls between opposite corners, one of them across the line of sight."""
    start, goal = _opposite_poses(rng)
    poses = np.array([start, goal])
    # One wall straddles the line of sight somewhere in its middle, so the straight line is shut.
    t = rng.uniform(0.35, 0.65)
    centre = start + t * (goal - start)
    direction = (goal - start) / np.linalg.norm(goal - start)
    normal = np.array([-direction[1], direction[0]])
    tilt = rng.uniform(-0.5, 0.5)  # [rad] from the perpendicular
    along = math.cos(tilt) * normal + math.sin(tilt) * direction
    length = rng.uniform(1.5, 3.0)
    offset = rng.uniform(-0.3, 0.3) * length
    blocker = np.concatenate([centre + (offset - length / 2) * along,
                              centre + (offset + length / 2) * along])
    walls = [blocker] + _clutter_walls(rng, int(rng.integers(6, 12)), poses)
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


def _symmetry(rng: np.random.Generator) -> Callable[[np.ndarray], np.ndarray]:
    """Return a random symmetry of the square map (rotation by k x 90 deg, maybe mirrored)."""
    turns, mirror = int(rng.integers(0, 4)), bool(rng.integers(0, 2))
    centre = np.array([SIZE_M / 2, SIZE_M / 2])
    angle = turns * math.pi / 2
    rotation = np.round(np.array([[math.cos(angle), -math.sin(angle)],
                                  [math.sin(angle), math.cos(angle)]]))
    if mirror:
        rotation = rotation @ np.diag([-1.0, 1.0])

    def apply(points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return (p - centre) @ rotation.T + centre
    return apply


def _draw_trap(rng: np.random.Generator) -> dict:
    """Draw a U-shaped cul-de-sac on the line of sight, open towards the start."""
    # Canonical frame: start on the west, goal on the east, the U's back wall in between.
    width = rng.uniform(2.2, 3.8)  # [m] across the opening
    depth = rng.uniform(1.5, 2.6)  # [m] from the opening to the back
    start = np.array([rng.uniform(0.9, 1.8), rng.uniform(2.5, 7.5)])
    goal = np.array([rng.uniform(8.2, 9.1), rng.uniform(2.5, 7.5)])
    back_x = rng.uniform(max(5.0, start[0] + depth + 1.2), 7.0)
    back_y = start[1] + (back_x - start[0]) / (goal[0] - start[0]) * (goal[1] - start[1])
    # Keep a passage of at least 1 m round both arms.
    back_y = float(np.clip(back_y, width / 2 + 1.0, SIZE_M - width / 2 - 1.0))
    low, high = back_y - width / 2, back_y + width / 2
    open_x = back_x - depth
    u_walls = [np.array([back_x, low, back_x, high]),
               np.array([open_x, low, back_x, low]),
               np.array([open_x, high, back_x, high])]
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    u_walls = [move(w.reshape(2, 2)).ravel() for w in u_walls]
    extra = _clutter_walls(rng, int(rng.integers(0, 3)), np.array([start, goal]),
                           length_m=(0.8, 1.8), keep_out=u_walls)
    walls = u_walls + extra
    return {'walls': [list(map(float, w)) for w in walls],
            **_pose_entries(rng, start, goal, heading_noise_deg=20.0)}


def _draw_gaps(rng: np.random.Generator) -> dict:
    """Draw a wall across the map with one or two narrow gaps off the line of sight."""
    wall_y = rng.uniform(4.0, 6.0)
    start = np.array([rng.uniform(1.0, 9.0), rng.uniform(0.9, wall_y - 1.6)])
    goal = np.array([rng.uniform(1.0, 9.0), rng.uniform(wall_y + 1.6, SIZE_M - 0.9)])
    sight_x = start[0] + (wall_y - start[1]) / (goal[1] - start[1]) * (goal[0] - start[0])
    count = int(rng.integers(1, 3))
    for _ in range(200):
        centres = np.sort(rng.uniform(1.2, SIZE_M - 1.2, count))
        # A few millimetres spare: rounding to DECIMALS must never narrow a gap below MIN_GAP_M.
        widths = rng.uniform(MIN_GAP_M + 0.005, MIN_GAP_M + 0.45, count)
        off_sight = np.all(np.abs(centres - sight_x) > widths / 2 + 1.0)
        apart = count == 1 or centres[1] - centres[0] > 2.0
        if off_sight and apart:
            break
    else:
        raise _Redraw('no gap placement off the line of sight')
    edges = np.concatenate([[0.0], np.ravel(np.column_stack([centres - widths / 2,
                                                             centres + widths / 2])), [SIZE_M]])
    pieces = [np.array([edges[k], wall_y, edges[k + 1], wall_y]) for k in range(0, len(edges), 2)]
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    walls = [move(w.reshape(2, 2)).ravel() for w in pieces]
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


def _draw_rooms(rng: np.random.Generator) -> dict:
    """Draw a grid of rooms joined by doors (a random spanning tree plus a few more)."""
    n = int(rng.integers(2, 4))
    side = SIZE_M / n
    # Doors between neighbouring rooms: a random depth-first spanning tree, then extra doors.
    doors = set()
    seen, stack = {(0, 0)}, [(0, 0)]
    while stack:
        i, j = stack[-1]
        options = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= i + di < n and 0 <= j + dj < n and (i + di, j + dj) not in seen]
        if not options:
            stack.pop()
            continue
        nxt = options[int(rng.integers(len(options)))]
        doors.add(frozenset([(i, j), nxt]))
        seen.add(nxt)
        stack.append(nxt)
    for i in range(n):
        for j in range(n):
            for nxt in ((i + 1, j), (i, j + 1)):
                if nxt[0] < n and nxt[1] < n and rng.random() < 0.25:
                    doors.add(frozenset([(i, j), nxt]))
    walls = []
    # Room (i, j) spans x in [i, i + 1] * side and y in [j, j + 1] * side.
    for i in range(n):
        for j in range(n):
            for (ni, nj), vertical in (((i + 1, j), True), ((i, j + 1), False)):
                if ni >= n or nj >= n:
                    continue
                fixed = (i + 1) * side if vertical else (j + 1) * side
                lo = (j if vertical else i) * side
                hi = lo + side
                span = [(lo, hi)]
                if frozenset([(i, j), (ni, nj)]) in doors:
                    width = rng.uniform(*DOOR_WIDTH_M)
                    door_lo = rng.uniform(lo + 0.4, hi - 0.4 - width)
                    span = [(lo, door_lo), (door_lo + width, hi)]
                for a, b in span:
                    walls.append([fixed, a, fixed, b] if vertical else [a, fixed, b, fixed])
    rooms = [{'name': f'room_{i}_{j}',
              'rect': [i * side, j * side, (i + 1) * side, (j + 1) * side]}
             for j in range(n) for i in range(n)]
    corner = int(rng.integers(0, 4))
    inset = rng.uniform(0.7, min(1.6, side - 0.9), 4)
    start = np.array([inset[0], inset[1]])
    goal = np.array([SIZE_M - inset[2], SIZE_M - inset[3]])
    flip = np.array([corner & 1, corner >> 1], dtype=bool)
    start[flip], goal[flip] = goal[flip], start[flip]
    return {'walls': walls, **_pose_entries(rng, start, goal), 'rooms': rooms}


_DRAWERS = {'clutter': _draw_clutter, 'trap': _draw_trap, 'gaps': _draw_gaps,
            'rooms': _draw_rooms}
