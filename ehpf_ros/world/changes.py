"""
What changes in a world: moving discs, doors that open and close, walls that come and go.

Three optional keys of a world file, in metres, seconds and attempts::

    moving:                                   # discs that move on their own
      - {radius: 0.2, speed: 0.3, waypoints: [[1, 1], [3, 1], [3, 2]]}    # a closed loop
      - {radius: 0.15, start: [2, 2], velocity: [0.2, -0.1],
         box: [1, 1, 4, 3]}                   # constant velocity, bouncing inside the box
    doors:                                    # walls that open and close within an attempt
      - {wall: [2, 0, 2, 1], period: 20, open: 8, phase: 0}     # open 8 s of every 20 s
      - {wall: [2, 2, 2, 3], open_at: [[0, 10], [30, 40]]}      # open in these intervals
    attempt_walls:                            # walls of some attempts only
      - {wall: [1, 1, 1, 2], from_attempt: 2}                   # shut from attempt 2 on
      - {wall: [3, 1, 3, 2], until_attempt: 1}                  # gone after attempt 1

Times are simulated seconds since the start of the attempt, so that every attempt of a run sees
the same motion; attempts count from 1. A moving disc on waypoints starts at the first one and
goes round the loop at its speed; a bouncing disc starts at ``start`` and reflects off the sides
of its box (its whole disc stays inside). A door is closed (a wall) except in its open times; a
periodic door is open for ``open`` seconds from ``phase`` on, every ``period``. Doors and attempt
walls are capsules of the world's ``wall_thickness``, as ``walls`` are.

Everything here is a pure function of time and attempt, so that a run stays a pure function of
its world, seed and commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CHANGE_KEYS = ('moving', 'doors', 'attempt_walls')
MAX_OBSTACLE_SPEED_MPS = 5.0  # [m/s] fastest a moving disc may go: ten times the robot's speed


@dataclass(frozen=True)
class MovingDisc:
    """
    A disc that moves on its own: round a closed loop of waypoints, or bouncing in a box.

    ``waypoints`` (N, 2) with ``speed_mps`` for a loop; else ``start``, ``velocity`` and ``box``.
    """

    radius_m: float
    waypoints: tuple[tuple[float, float], ...] = ()  # [m] the loop's corners, in order
    speed_mps: float = 0.0  # [m/s] along the loop
    start: tuple[float, float] = (0.0, 0.0)  # [m] where a bouncing disc starts
    velocity: tuple[float, float] = (0.0, 0.0)  # [m/s] a bouncing disc's velocity at t = 0
    box: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # [m] xmin, ymin, xmax, ymax

    @property
    def loops(self) -> bool:
        """Tell whether the disc goes round waypoints (else it bounces in its box)."""
        return bool(self.waypoints)

    def position(self, t_s: float) -> np.ndarray:
        """Return the disc's centre (x, y) [m] at ``t_s`` seconds since the attempt started."""
        if self.loops:
            return self._on_loop(self.speed_mps * t_s)
        lower = np.array(self.box[:2]) + self.radius_m
        upper = np.array(self.box[2:]) - self.radius_m
        return lower + _triangle(np.array(self.start) - lower + np.array(self.velocity) * t_s,
                                 upper - lower)

    def velocity_at(self, t_s: float) -> np.ndarray:
        """Return the disc's velocity (vx, vy) [m/s] at ``t_s`` (the one after a corner)."""
        if self.loops:
            _, edge, length, _ = self._leg(self.speed_mps * t_s)
            return self.speed_mps * edge / length
        lower = np.array(self.box[:2]) + self.radius_m
        span = np.array(self.box[2:]) - self.radius_m - lower
        unfolded = np.array(self.start) - lower + np.array(self.velocity) * t_s
        # Going up on the even laps of the unfolded line, down on the odd ones.
        laps = np.floor_divide(unfolded, np.where(span > 0.0, span, 1.0))
        direction = np.where(laps % 2 == 1, -1.0, 1.0)
        return np.where(span > 0.0, direction, 0.0) * np.array(self.velocity)  # 0: no room

    def _leg(self, distance_m: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Return the loop's leg ``distance_m`` along: its corner, edge, length, and how far in."""
        points = np.array(self.waypoints, float)
        corners = np.vstack([points, points[:1]])
        edges = np.diff(corners, axis=0)
        lengths = np.linalg.norm(edges, axis=1)
        ends = np.cumsum(lengths)
        along = distance_m % ends[-1]
        i = min(int(np.searchsorted(ends, along, side='right')), len(edges) - 1)
        return corners[i], edges[i], float(lengths[i]), float(along - (ends[i] - lengths[i]))

    def _on_loop(self, distance_m: float) -> np.ndarray:
        corner, edge, length, into = self._leg(distance_m)
        return corner + edge * (into / length)


def _triangle(x: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Fold an unbounded coordinate into [0, span] by reflection at both ends (0 if span is 0)."""
    period = 2.0 * span
    with np.errstate(invalid='ignore', divide='ignore'):
        folded = np.where(span > 0.0, np.mod(x, np.where(period > 0.0, period, 1.0)), 0.0)
    return np.where(folded > span, period - folded, folded)


@dataclass(frozen=True)
class Door:
    """A wall that opens and closes: periodically, or in given intervals of attempt time."""

    wall: tuple[float, float, float, float]  # [m] centre line x1, y1, x2, y2
    period_s: float = 0.0  # [s] of a periodic door; 0 for one with open intervals
    open_s: float = 0.0  # [s] open in every period
    phase_s: float = 0.0  # [s] when it first opens
    open_at: tuple[tuple[float, float], ...] = ()  # [s] intervals [from, to) it is open

    def is_open(self, t_s: float) -> bool:
        """Tell whether the door is open ``t_s`` seconds after the attempt started."""
        if self.period_s > 0.0:
            return (t_s - self.phase_s) % self.period_s < self.open_s and t_s >= self.phase_s
        return any(start <= t_s < end for start, end in self.open_at)


@dataclass(frozen=True)
class AttemptWall:
    """A wall present from attempt ``from_attempt`` to ``until_attempt`` (None: for ever)."""

    wall: tuple[float, float, float, float]  # [m] centre line x1, y1, x2, y2
    from_attempt: int = 1
    until_attempt: int | None = None

    def present(self, attempt: int) -> bool:
        """Tell whether the wall stands in attempt ``attempt`` (counting from 1)."""
        return self.from_attempt <= attempt and (self.until_attempt is None
                                                 or attempt <= self.until_attempt)


@dataclass(frozen=True)
class Changes:
    """Everything of a world that moves or changes; empty for a static world."""

    moving: tuple[MovingDisc, ...] = ()
    doors: tuple[Door, ...] = ()
    attempt_walls: tuple[AttemptWall, ...] = ()

    def __bool__(self) -> bool:
        """Tell whether anything changes at all."""
        return bool(self.moving or self.doors or self.attempt_walls)

    def standing(self, attempt: int, t_s: float) -> np.ndarray:
        """Return, in the order of :meth:`all_walls`, whether each door is shut, wall stands."""
        return np.array([not door.is_open(t_s) for door in self.doors]
                        + [wall.present(attempt) for wall in self.attempt_walls], bool)

    def walls_at(self, attempt: int, t_s: float) -> np.ndarray:
        """Return the (N, 4) centre lines of the doors shut and attempt walls standing then."""
        return self.all_walls()[self.standing(attempt, t_s)]

    def discs_at(self, t_s: float) -> np.ndarray:
        """Return the (N, 3) centres and radii (x, y, r) [m] of the moving discs then."""
        return np.array([[*disc.position(t_s), disc.radius_m] for disc in self.moving],
                        float).reshape(-1, 3)

    def all_walls(self) -> np.ndarray:
        """Return the (N, 4) centre lines of every door and attempt wall, shut or not."""
        walls = [door.wall for door in self.doors] + [w.wall for w in self.attempt_walls]
        return np.array(walls, float).reshape(-1, 4)


def changes_to_dict(changes: Changes) -> dict:
    """Return the world-file keys of ``changes`` (none of a static world), as parse reads them."""
    entries = {'moving': [_disc_entry(d) for d in changes.moving],
               'doors': [_door_entry(d) for d in changes.doors],
               'attempt_walls': [_attempt_wall_entry(w) for w in changes.attempt_walls]}
    return {key: value for key, value in entries.items() if value}


def _disc_entry(disc: MovingDisc) -> dict:
    if disc.loops:
        return {'radius': disc.radius_m, 'speed': disc.speed_mps,
                'waypoints': [list(point) for point in disc.waypoints]}
    return {'radius': disc.radius_m, 'start': list(disc.start), 'velocity': list(disc.velocity),
            'box': list(disc.box)}


def _door_entry(door: Door) -> dict:
    if door.period_s > 0.0:
        return {'wall': list(door.wall), 'period': door.period_s, 'open': door.open_s,
                'phase': door.phase_s}
    return {'wall': list(door.wall), 'open_at': [list(interval) for interval in door.open_at]}


def _attempt_wall_entry(wall: AttemptWall) -> dict:
    entry = {'wall': list(wall.wall), 'from_attempt': wall.from_attempt}
    if wall.until_attempt is not None:
        entry['until_attempt'] = wall.until_attempt
    return entry


def parse_changes(check, data: dict, bounds) -> Changes:
    """
    Return the :class:`Changes` of a world file's mapping; fail naming the key otherwise.

    ``check`` is the world loader's checker (its ``fail``, ``numbers``, ``size``, ``positive``,
    ``mapping``), ``bounds`` the world's (xmin, ymin, xmax, ymax).
    """
    return Changes(
        moving=tuple(_moving_disc(check, f'moving[{i}]', entry, bounds)
                     for i, entry in enumerate(_entries(check, data, 'moving'))),
        doors=tuple(_door(check, f'doors[{i}]', entry, bounds)
                    for i, entry in enumerate(_entries(check, data, 'doors'))),
        attempt_walls=tuple(_attempt_wall(check, f'attempt_walls[{i}]', entry, bounds)
                            for i, entry in enumerate(_entries(check, data, 'attempt_walls'))))


def _entries(check, data: dict, key: str) -> list:
    value = data.get(key)
    if value is None:
        return []
    if not isinstance(value, list):
        check.fail(key, f'must be a list of mappings, got {value!r}')
    return value


def _only(check, key: str, entry: dict, allowed: tuple[str, ...]):
    unknown = sorted(set(entry) - set(allowed))
    if unknown:
        check.fail(key, f'has unknown key(s) {unknown}; it takes {list(allowed)}')


def _point_inside(check, key: str, point, bounds, margin: float = 0.0):
    xmin, ymin, xmax, ymax = bounds
    x, y = point
    if not (xmin + margin <= x <= xmax - margin and ymin + margin <= y <= ymax - margin):
        check.fail(key, f'({x:g}, {y:g}) leaves the bounds {tuple(bounds)}'
                   + (f' by the radius {margin:g} m' if margin else ''))


def _moving_disc(check, key: str, entry, bounds) -> MovingDisc:
    entry = check.mapping(key, entry, ('radius',))
    radius = check.size(f'{key}.radius', entry['radius'])
    if 'waypoints' in entry:
        _only(check, key, entry, ('radius', 'speed', 'waypoints'))
        if 'speed' not in entry:
            check.fail(key, 'goes round waypoints and needs a speed [m/s]')
        speed = _speed(check, f'{key}.speed', entry['speed'])
        points = entry['waypoints']
        if not isinstance(points, list) or len(points) < 2:
            check.fail(f'{key}.waypoints', f'must be a list of two [x, y] or more, got '
                       f'{points!r}')
        waypoints = tuple(check.numbers(f'{key}.waypoints[{j}]', point, 2)
                          for j, point in enumerate(points))
        for j, point in enumerate(waypoints):
            _point_inside(check, f'{key}.waypoints[{j}]', point, bounds, radius)
        loop = np.array(waypoints + waypoints[:1])
        if not np.linalg.norm(np.diff(loop, axis=0), axis=1).sum() > 0.0:
            check.fail(f'{key}.waypoints', 'are all one point: give a speed 0 disc as a circle')
        return MovingDisc(radius, waypoints=waypoints, speed_mps=speed)
    if not {'start', 'velocity', 'box'} <= set(entry):
        check.fail(key, 'needs waypoints and a speed (a loop), or start, velocity and box '
                   '(bouncing)')
    _only(check, key, entry, ('radius', 'start', 'velocity', 'box'))
    box = check.numbers(f'{key}.box', entry['box'], 4)
    if not (box[2] - box[0] >= 2 * radius and box[3] - box[1] >= 2 * radius):
        check.fail(f'{key}.box', f'{list(box)} must be at least the disc ({2 * radius:g} m) '
                   'across')
    for corner in (box[:2], box[2:]):
        _point_inside(check, f'{key}.box', corner, bounds)
    start = check.numbers(f'{key}.start', entry['start'], 2)
    _point_inside(check, f'{key}.start', start, box, radius)
    velocity = check.numbers(f'{key}.velocity', entry['velocity'], 2)
    _speed(check, f'{key}.velocity', math.hypot(*velocity), allow_zero=True)
    return MovingDisc(radius, start=start, velocity=velocity, box=box)


def _speed(check, key: str, value, allow_zero: bool = False) -> float:
    speed = check.number(key, value) if allow_zero else check.positive(key, value)
    if not 0.0 <= speed <= MAX_OBSTACLE_SPEED_MPS:
        check.fail(key, f'must be from 0 to {MAX_OBSTACLE_SPEED_MPS:g} m/s, got {speed:g}')
    return speed


def _wall(check, key: str, value, bounds) -> tuple[float, float, float, float]:
    x1, y1, x2, y2 = check.numbers(key, value, 4)
    check.size(f'{key} length', math.hypot(x2 - x1, y2 - y1))
    for point in ((x1, y1), (x2, y2)):
        _point_inside(check, key, point, bounds)
    return x1, y1, x2, y2


def _door(check, key: str, entry, bounds) -> Door:
    entry = check.mapping(key, entry, ('wall',))
    wall = _wall(check, f'{key}.wall', entry['wall'], bounds)
    if 'open_at' in entry:
        _only(check, key, entry, ('wall', 'open_at'))
        intervals = entry['open_at']
        if not isinstance(intervals, list):
            check.fail(f'{key}.open_at', f'must be a list of [from, to] [s], got {intervals!r}')
        open_at = tuple(check.numbers(f'{key}.open_at[{j}]', interval, 2)
                        for j, interval in enumerate(intervals))
        for j, (start, end) in enumerate(open_at):
            if not 0.0 <= start < end:
                check.fail(f'{key}.open_at[{j}]', f'needs 0 <= from < to, got [{start}, {end}]')
        return Door(wall, open_at=open_at)
    if not {'period', 'open'} <= set(entry):
        check.fail(key, 'needs open_at (intervals), or period and open [s] (periodic)')
    _only(check, key, entry, ('wall', 'period', 'open', 'phase'))
    period = check.positive(f'{key}.period', entry['period'])
    open_s = check.number(f'{key}.open', entry['open'])
    if not 0.0 <= open_s <= period:
        check.fail(f'{key}.open', f'must be from 0 to the period {period:g} s, got {open_s:g}')
    phase = check.number(f'{key}.phase', entry.get('phase', 0.0))
    if phase < 0.0:
        check.fail(f'{key}.phase', f'must be at least 0 s, got {phase:g}')
    return Door(wall, period_s=period, open_s=open_s, phase_s=phase)


def _attempt_wall(check, key: str, entry, bounds) -> AttemptWall:
    entry = check.mapping(key, entry, ('wall',))
    _only(check, key, entry, ('wall', 'from_attempt', 'until_attempt'))
    wall = _wall(check, f'{key}.wall', entry['wall'], bounds)
    first = _attempt(check, f'{key}.from_attempt', entry.get('from_attempt', 1))
    last = entry.get('until_attempt')
    if last is not None:
        last = _attempt(check, f'{key}.until_attempt', last)
        if last < first:
            check.fail(key, f'stands from attempt {first} until {last}: never')
    if first == 1 and last is None:
        check.fail(key, 'stands in every attempt: make it one of walls')
    return AttemptWall(wall, first, last)


def _attempt(check, key: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        check.fail(key, f'must be an attempt number from 1, got {value!r}')
    return value
