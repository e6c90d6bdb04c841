"""
Seeded random worlds for evaluation beyond the two scenarios of the paper.

Every world is drawn as the mapping of a world file and passed through
:func:`ehpf_ros.world.model.parse_world`, so it obeys the same validation as the shipped worlds. A
draw whose goal the disk robot cannot reach
(:func:`ehpf_ros.evaluation.shortest_path.shortest_path`), or whose start or goal sits too near a
wall, is thrown away and drawn again from the next sub-seed, so that ``random_world(seed, kind,
sensor, radius_m)`` is a pure function of its arguments. Every margin that keeps a passage or a
pose clear is counted beyond the robot radius of the world drawn, so a larger robot gets wider gaps
and doors.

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
    a 2 x 2 or 3 x 3 grid of labelled rooms joined by doors, from one corner room to the other;
``crossing``
    4 to 7 walls that meet: one across the line of sight, at least one wall crossing another
    (an X) and one ending on another or sharing an end with it (a T, or a V-shaped pocket);
``posts``
    a post field across the map between start and goal, the clutter of ground-navigation
    benchmarks: round posts of 0.15 m diameter on a lattice whose column and row gaps range
    from 2 r + 0.05 m up, with posts removed at random, always with some passage the robot
    passes with 0.15 m to spare on each side;
``zigzag``
    two to four baffles from alternate sides of the map: a corridor that zig-zags to the goal;
``far_door``
    one wall across the map with a single door at least 3 m off the line of sight.

A post of a ``posts`` world is a wall of ``POST_LENGTH_M`` (2 mm) in a world whose
``wall_thickness`` is the post diameter: a capsule 2 mm longer than it is wide, which the
physics, the ray caster and the shortest path all treat as the walls they are. The world format
has round posts of their own (``circles``) now; the family keeps its walls so that a seed draws
the world it always drew, and the suites' figures stay comparable. In a ``posts`` world the
outer walls are as thick as the posts.

:func:`evaluation_suite` is the classic mix (the first four kinds, two_walls' robot and sensor);
:func:`backslide_suite` cycles over the families that tempt a later attempt to do worse than an
earlier one, and over sensors of 180, 270 and 360 degrees and robot radii of 0.15 to 0.3 m.
"""

from __future__ import annotations

import math
from pathlib import Path
import re

import numpy as np
import yaml

from ehpf_ros.evaluation.shortest_path import NoPathError, shortest_path
from ehpf_ros.evaluation.world_layouts import (DECIMALS, DRAWERS, GAP_MARGIN_M, POSE_MARGIN_M,
                                               Redraw, ROBOT_RADIUS_M, SIZE_M, WALL_THICKNESS_M)
from ehpf_ros.world.changes import changes_to_dict
from ehpf_ros.world.model import parse_world, World, WorldError

KINDS = ('clutter', 'trap', 'gaps', 'rooms')  # the classic kinds, evaluation_suite's mix
NEW_KINDS = ('crossing', 'posts', 'zigzag', 'far_door', 'maze')
ALL_KINDS = KINDS + NEW_KINDS  # the order fixes each kind's random stream: only append
BACKSLIDE_FAMILIES = ('crossing', 'posts', 'rooms', 'trap', 'zigzag', 'far_door')
DEFAULT_SENSOR = {'range': 1.5, 'fov_deg': 360, 'beams': 360}  # like two_walls
MIN_GAP_M = 2 * ROBOT_RADIUS_M + WALL_THICKNESS_M + GAP_MARGIN_M  # [m] for the default robot
MAX_DRAWS = 100  # sub-seeds tried before giving up
SUITE_STRIDE = 1000  # seeds of suite `s` are s * SUITE_STRIDE + i
FOVS_DEG = (180, 270, 360)  # sensor fields of view of the backslide suite
SENSOR_RANGE_M = (1.5, 3.0)  # [m] range of drawn sensor ranges
BEAM_SPACING_DEG = 1.0  # [deg] angle between neighbouring beams of a drawn sensor
RADIUS_RANGE_M = (0.15, 0.30)  # [m] range of drawn robot radii
RADIUS_STRATA = 4  # the radius range is cut in this many bands, visited in turn per family
BODY_STREAM = 7  # first entropy word of the robot and sensor draws, apart from the layouts'


def random_world(seed: int, kind: str = 'clutter', sensor: dict | None = None,
                 radius_m: float = ROBOT_RADIUS_M, name: str | None = None) -> World:
    """
    Return a seeded random world of the given kind that the disk robot can solve.

    ``sensor`` is a world-file sensor mapping (range, fov_deg, beams); two_walls' by default.
    ``radius_m`` is the robot radius the world is drawn for, ``name`` the world's name
    (``<kind>_<seed>`` by default). The same arguments always give the same world.
    """
    if kind not in DRAWERS:
        raise ValueError(f'unknown world kind {kind!r}; choose one of {list(ALL_KINDS)}')
    for draw in range(MAX_DRAWS):
        rng = np.random.default_rng([seed, ALL_KINDS.index(kind), draw])
        try:
            drawn = DRAWERS[kind](rng, radius_m)
        except Redraw:
            continue
        data = _rounded({'name': name or f'{kind}_{seed}', 'bounds': [0.0, 0.0, SIZE_M, SIZE_M],
                         'wall_thickness': drawn.get('wall_thickness', WALL_THICKNESS_M),
                         'walls': drawn['walls'], 'robot': {'radius': radius_m},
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
            if 'route_clearance_m' in drawn:
                shortest_path(world, extra_clearance_m=drawn['route_clearance_m'])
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


def backslide_suite(n: int = 60, seed: int = 0,
                    families: tuple[str, ...] = BACKSLIDE_FAMILIES) -> list[World]:
    """
    Return ``n`` worlds cycling over ``families``, robot radii and sensors, for backslide studies.

    World i is of family ``families[i % F]`` (F families); its round ``j = i // F`` chooses the
    field of view ``FOVS_DEG[j % 3]`` and the band ``j % RADIUS_STRATA`` of RADIUS_RANGE_M the
    radius is drawn in, so that every family meets every sensor and every size of robot within
    a dozen rounds. Radius (to the centimetre) and sensor range (to the decimetre) are drawn
    from (seed, i), the layout from seed·1000 + i. Names read ``<family>_r<cm>_fov<deg>_<i>``.
    """
    if n > SUITE_STRIDE:
        raise ValueError(f'a suite holds at most {SUITE_STRIDE} worlds, asked for {n}')
    worlds = []
    for i in range(n):
        family = families[i % len(families)]
        round_ = i // len(families)
        fov_deg = FOVS_DEG[round_ % len(FOVS_DEG)]
        rng = np.random.default_rng([BODY_STREAM, seed, i])
        low, high = RADIUS_RANGE_M
        band = (high - low) / RADIUS_STRATA
        radius = round(low + band * (round_ % RADIUS_STRATA + rng.uniform()), 2)
        sensor = sensor_for(fov_deg, round(rng.uniform(*SENSOR_RANGE_M), 1))
        name = f'{family}_r{round(radius * 100)}_fov{fov_deg}_{i}'
        worlds.append(random_world(seed * SUITE_STRIDE + i, family, sensor, radius, name))
    return worlds


def sensor_for(fov_deg: float, range_m: float) -> dict:
    """Return the world-file sensor of a field of view with beams BEAM_SPACING_DEG apart."""
    steps = int(round(fov_deg / BEAM_SPACING_DEG))
    # A full circle's last beam would repeat its first; a partial one has both edge beams.
    beams = steps if math.isclose(fov_deg, 360.0) else steps + 1
    return {'range': range_m, 'fov_deg': fov_deg, 'beams': beams}


def kind_of(world_name: str) -> str:
    """Return the kind (family) a generated world's name starts with."""
    for kind in sorted(ALL_KINDS, key=len, reverse=True):
        if re.match(rf'{kind}_(r\d+_fov\d+_)?\d+$', world_name):
            return kind
    raise ValueError(f'{world_name!r} is not the name of a generated world')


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
    if world.circles:
        data['circles'] = [list(circle) for circle in world.circles]
    if world.map_file:
        data['map'] = str(Path(world.map_file).resolve())
    return {**data, **changes_to_dict(world.changes)}


def write_world(world: World, path: str | Path) -> Path:
    """Write a world as a YAML world file that load_world reads back equal (but for source)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(world_to_dict(world), sort_keys=False, default_flow_style=None)
    path.write_text(f'# A random world from ehpf_ros.evaluation.worldgen, {world.source}\n' + text)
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
