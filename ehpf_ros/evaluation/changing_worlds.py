"""
Seeded changing worlds: the backslide suite's worlds with something that moves or comes and goes.

Each world of :func:`changing_suite` is a world of the backslide suite
(:func:`ehpf_ros.evaluation.worldgen.backslide_suite`: its families, sensors and robot radii)
with one change of a kind, the kinds in turn:

``disc``
    a disc of 0.15 to 0.25 m that goes to and fro across the straight line from start to goal,
    through its middle and at right angles to it, at 0.2 to 0.4 m/s: the moving obstacle that
    crosses the robot's way;
``door_closes``
    a wall from attempt 2 on across the middle of the shortest path of attempt 1's layout: the
    way attempt 1 learned is shut, and another one stays (the goal is still reachable);
``shortcut_opens``
    a wall in attempt 1 only across the middle of the shortest path: attempt 1 goes round, and
    the later attempts can learn the way that opened.

A draw that does not fit (a disc whose way leaves the bounds or comes near start or goal, a
wall that blocks nothing or everything) is drawn again, up to MAX_DRAWS times; a base world that
no change of the kind fits (a zig-zag corridor, which any wall across shuts) is passed over for
the next one. The suite is a pure function of (n, seed). Names read
``<kind>-<base world's name>``.
"""

from __future__ import annotations

import math

import numpy as np

from ehpf_ros.evaluation.shortest_path import NoPathError, shortest_path
from ehpf_ros.evaluation.worldgen import backslide_suite, SUITE_STRIDE, world_to_dict
from ehpf_ros.world.model import parse_world, point_segment_distance, World, WorldError

CHANGE_KINDS = ('disc', 'door_closes', 'shortcut_opens')
SEPARATOR = '-'  # between a changing world's kind and its base world's name
CHANGE_STREAM = 7  # random stream of the changes, beside the base worlds' own
MAX_DRAWS = 40  # sub-seeds tried before a world is given up as unfit
DISC_RADIUS_M = (0.15, 0.25)  # [m]
DISC_SPEED_MPS = (0.2, 0.4)  # [m/s]
DISC_REACH_M = (1.0, 2.5)  # [m] how far to either side of the line it goes
POSE_CLEARANCE_M = 0.5  # [m] a disc's way keeps this clear of start and goal, beyond both radii
WALL_HALF_LENGTH_M = (0.8, 2.5)  # [m] half the length of a wall across the shortest path
MIN_DETOUR_M = 0.3  # [m] a wall across the way must lengthen the shortest path by this much


def changing_suite(n: int = 21, seed: int = 0) -> list[World]:
    """Return ``n`` changing worlds, their kinds in turn, on the backslide suite's worlds."""
    worlds, bases, next_base = [], [], 0
    while len(worlds) < n:
        if next_base == len(bases):
            bases = backslide_suite(min(max(2 * len(bases), 2 * n), SUITE_STRIDE), seed)
            if next_base == len(bases):
                raise ValueError(f'the backslide suite of seed {seed} has too few worlds that '
                                 f'take {n} changes')
        base, i = bases[next_base], next_base
        next_base += 1
        kind = CHANGE_KINDS[len(worlds) % len(CHANGE_KINDS)]
        try:
            worlds.append(changed_world(base, kind,
                                        np.random.default_rng([CHANGE_STREAM, seed, i])))
        except ValueError:
            continue  # no change of this kind fits this base world: the next one takes it
    return worlds


def change_kind_of(world_name: str) -> str:
    """Return the change kind a changing world's name starts with; ValueError if none."""
    kind, separator, _ = world_name.partition(SEPARATOR)
    if not separator or kind not in CHANGE_KINDS:
        raise ValueError(f'{world_name!r} is not the name of a changing world')
    return kind


def changed_world(base: World, kind: str, rng: np.random.Generator) -> World:
    """Return ``base`` with one change of ``kind`` drawn from ``rng``; ValueError if none fits."""
    data = world_to_dict(base)
    data['name'] = f'{kind}{SEPARATOR}{base.name}'
    draw = {'disc': _disc, 'door_closes': _closing_wall, 'shortcut_opens': _opening_wall}[kind]
    for _ in range(MAX_DRAWS):
        change = draw(base, rng)
        if change is None:
            continue
        try:
            return parse_world({**data, **change})
        except WorldError:
            continue
    raise ValueError(f'no {kind} change fits {base.name} in {MAX_DRAWS} draws')


def _disc(base: World, rng: np.random.Generator) -> dict | None:
    start, goal = np.array(base.start[:2]), np.array(base.goal)
    along = goal - start
    normal = np.array([-along[1], along[0]]) / np.linalg.norm(along)
    middle = start + along * rng.uniform(0.35, 0.65)
    radius = round(float(rng.uniform(*DISC_RADIUS_M)), 2)
    reach = rng.uniform(*DISC_REACH_M, size=2)
    ends = np.round([middle + normal * reach[0], middle - normal * reach[1]], 2)
    xmin, ymin, xmax, ymax = base.bounds
    margin = radius + base.wall_thickness_m
    if np.any(ends < [xmin + margin, ymin + margin]) or np.any(ends > [xmax - margin,
                                                                       ymax - margin]):
        return None
    keep = radius + base.robot_radius_m + POSE_CLEARANCE_M
    way = ends.reshape(1, 4)
    if point_segment_distance(np.array([start, goal]), way).min() < keep:
        return None
    speed = round(float(rng.uniform(*DISC_SPEED_MPS)), 2)
    return {'moving': [{'radius': radius, 'speed': speed, 'waypoints': ends.tolist()}]}


def _across_the_way(base: World, rng: np.random.Generator) -> list[float] | None:
    """Return a wall across the middle of the shortest path that lengthens it, or None."""
    try:
        path = shortest_path(base)
    except NoPathError:
        return None
    points = path.path
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    at = rng.uniform(0.35, 0.65) * steps.sum()
    k = min(int(np.searchsorted(np.cumsum(steps), at)), len(steps) - 1)
    direction = (points[k + 1] - points[k]) / steps[k]
    centre = points[k] + direction * (at - (np.cumsum(steps)[k] - steps[k]))
    half = rng.uniform(*WALL_HALF_LENGTH_M)
    normal = np.array([-direction[1], direction[0]])
    xmin, ymin, xmax, ymax = base.bounds
    ends = np.clip([centre - normal * half, centre + normal * half], [xmin, ymin], [xmax, ymax])
    wall = np.round(ends, 2).reshape(4).tolist()
    if math.hypot(wall[2] - wall[0], wall[3] - wall[1]) < 0.5:
        return None
    data = world_to_dict(base)
    data['walls'] = data['walls'] + [wall]
    try:
        blocked = shortest_path(parse_world(data))
    except (NoPathError, WorldError):
        return None  # it shuts every way, or lies on start or goal
    if blocked.length_m < path.length_m + MIN_DETOUR_M:
        return None
    return wall


def _closing_wall(base: World, rng: np.random.Generator) -> dict | None:
    wall = _across_the_way(base, rng)
    return None if wall is None else {'attempt_walls': [{'wall': wall, 'from_attempt': 2}]}


def _opening_wall(base: World, rng: np.random.Generator) -> dict | None:
    wall = _across_the_way(base, rng)
    return None if wall is None else {'attempt_walls': [{'wall': wall, 'until_attempt': 1}]}
