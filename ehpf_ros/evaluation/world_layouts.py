"""
The layouts of the seeded world families: walls, start and goal drawn from a generator.

One drawer per kind (:data:`DRAWERS`): it takes a numpy generator and the robot radius and
returns the walls, start and goal (and rooms) of a world file, or raises :class:`Redraw` when
it found no acceptable layout. :mod:`ehpf_ros.evaluation.worldgen` validates what they draw and
keeps only worlds the disk robot can solve; the kinds are described there.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ehpf_ros.world.model import point_segment_distance

SIZE_M = 10.0  # [m] side of the square map
WALL_THICKNESS_M = 0.1  # [m]
ROBOT_RADIUS_M = 0.2  # [m]
POSE_MARGIN_M = 0.35  # [m] start and goal keep this much beyond the radius from every wall
DOOR_WIDTH_M = (0.8, 1.1)  # [m] range of door widths (centre line ends) for the default robot
DECIMALS = 3  # coordinates are rounded to millimetres, so that files read well
ROUNDING_SPARE_M = 0.005  # [m] added to a drawn minimum so that rounding never goes below it
POST_DIAMETER_M = 0.15  # [m] the world's wall thickness in a posts world
POST_LENGTH_M = 0.002  # [m] centre line of a post: the world format refuses zero length
POST_GAP_MARGIN_M = 0.05  # [m] the narrowest passage between posts is 2 r + this
POST_GAP_SPREAD_M = 0.35  # [m] lattice gaps are drawn up to this much wider than the narrowest
POST_ROUTE_CLEARANCE_M = 0.15  # [m] some route passes the posts with this much beyond the radius
GAP_MARGIN_M = 0.15  # [m] a gap is at least 2 r + t + this between the wall ends


class Redraw(Exception):
    """A drawer found no acceptable layout with this generator; try the next sub-seed."""


def min_gap_m(radius_m: float, thickness_m: float = WALL_THICKNESS_M) -> float:
    """Return the narrowest gap [m] between wall ends (centre lines) a world holds for a radius."""
    return 2 * radius_m + thickness_m + GAP_MARGIN_M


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


def _keep_clear_m(radius_m: float) -> float:
    """Return how far [m] a random wall's centre line stays from start and goal."""
    return radius_m + WALL_THICKNESS_M / 2 + POSE_MARGIN_M + 0.3


def _clutter_walls(rng: np.random.Generator, count: int, poses: np.ndarray, radius_m: float,
                   length_m: tuple[float, float] = (1.0, 3.0),
                   keep_out: list[np.ndarray] = ()) -> list[np.ndarray]:
    """Return ``count`` random walls clear of the poses and not crossing ``keep_out`` walls."""
    walls = []
    keep_clear = _keep_clear_m(radius_m)
    for _ in range(20 * count):
        if len(walls) == count:
            break
        wall = _random_segment(rng, length_m)
        if _far_from(poses, wall, keep_clear) and not any(_crosses(wall, w) for w in keep_out):
            walls.append(wall)
    return walls


def _draw_clutter(rng: np.random.Generator, radius_m: float) -> dict:
    """Draw random walls between opposite corners, one of them across the line of sight."""
    start, goal = _opposite_poses(rng)
    poses = np.array([start, goal])
    walls = [_sight_blocker(rng, start, goal)]
    walls += _clutter_walls(rng, int(rng.integers(6, 12)), poses, radius_m)
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


def _sight_blocker(rng: np.random.Generator, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Return a wall straddling the line of sight in its middle, so the straight way is shut."""
    t = rng.uniform(0.35, 0.65)
    centre = start + t * (goal - start)
    direction = (goal - start) / np.linalg.norm(goal - start)
    normal = np.array([-direction[1], direction[0]])
    tilt = rng.uniform(-0.5, 0.5)  # [rad] from the perpendicular
    along = math.cos(tilt) * normal + math.sin(tilt) * direction
    length = rng.uniform(1.5, 3.0)
    offset = rng.uniform(-0.3, 0.3) * length
    return np.concatenate([centre + (offset - length / 2) * along,
                           centre + (offset + length / 2) * along])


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


def _draw_trap(rng: np.random.Generator, radius_m: float) -> dict:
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
    extra = _clutter_walls(rng, int(rng.integers(0, 3)), np.array([start, goal]), radius_m,
                           length_m=(0.8, 1.8), keep_out=u_walls)
    walls = u_walls + extra
    return {'walls': [list(map(float, w)) for w in walls],
            **_pose_entries(rng, start, goal, heading_noise_deg=20.0)}


def _draw_gaps(rng: np.random.Generator, radius_m: float) -> dict:
    """Draw a wall across the map with one or two narrow gaps off the line of sight."""
    wall_y = rng.uniform(4.0, 6.0)
    start = np.array([rng.uniform(1.0, 9.0), rng.uniform(0.9, wall_y - 1.6)])
    goal = np.array([rng.uniform(1.0, 9.0), rng.uniform(wall_y + 1.6, SIZE_M - 0.9)])
    sight_x = start[0] + (wall_y - start[1]) / (goal[1] - start[1]) * (goal[0] - start[0])
    count = int(rng.integers(1, 3))
    min_gap = min_gap_m(radius_m)
    for _ in range(200):
        centres = np.sort(rng.uniform(1.2, SIZE_M - 1.2, count))
        # A few millimetres spare: rounding to DECIMALS must never narrow a gap below the least.
        widths = rng.uniform(min_gap + 0.005, min_gap + 0.45, count)
        off_sight = np.all(np.abs(centres - sight_x) > widths / 2 + 1.0)
        apart = count == 1 or centres[1] - centres[0] > 2.0
        if off_sight and apart:
            break
    else:
        raise Redraw('no gap placement off the line of sight')
    edges = np.concatenate([[0.0], np.ravel(np.column_stack([centres - widths / 2,
                                                             centres + widths / 2])), [SIZE_M]])
    pieces = [np.array([edges[k], wall_y, edges[k + 1], wall_y]) for k in range(0, len(edges), 2)]
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    walls = [move(w.reshape(2, 2)).ravel() for w in pieces]
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


def _draw_rooms(rng: np.random.Generator, radius_m: float) -> dict:
    """Draw a grid of rooms joined by doors (a random spanning tree plus a few more)."""
    # A larger robot gets doors wider by its larger diameter: the same room to spare.
    widen = 2 * (radius_m - ROBOT_RADIUS_M)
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
                    width = rng.uniform(DOOR_WIDTH_M[0] + widen, DOOR_WIDTH_M[1] + widen)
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


def _rotated(vector: np.ndarray, angle_rad: float) -> np.ndarray:
    """Return a 2-vector turned counter-clockwise by an angle."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


def _inside_map(wall: np.ndarray, margin_m: float = 0.3) -> bool:
    """Return whether both ends of a wall centre line lie ``margin_m`` inside the border."""
    return bool(np.all((wall >= margin_m) & (wall <= SIZE_M - margin_m)))


def _joined_wall(rng: np.random.Generator, base: np.ndarray, joint: str) -> np.ndarray:
    """
    Return a wall that meets ``base``: across it (X), from a point on it (T), from an end (V).

    An X or T meets the base at 35 to 90 degrees in its middle half; a V leaves one end of the
    base at 25 to 60 degrees to it, so the two walls make a pocket that opens away from the apex.
    """
    a, b = base[:2], base[2:]
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if joint == 'V':
        apex, other = (a, b) if rng.random() < 0.5 else (b, a)
        away = (other - apex) / np.linalg.norm(other - apex)
        direction = _rotated(away, sign * math.radians(rng.uniform(25.0, 60.0)))
        return np.concatenate([apex, apex + rng.uniform(1.0, 2.2) * direction])
    point = a + rng.uniform(0.25, 0.75) * (b - a)
    along = (b - a) / np.linalg.norm(b - a)
    direction = _rotated(along, sign * math.radians(rng.uniform(35.0, 90.0)))
    length = rng.uniform(1.2, 2.5)
    if joint == 'T':
        return np.concatenate([point, point + length * direction])
    share = rng.uniform(0.3, 0.7)  # of the X wall before the crossing point
    return np.concatenate([point - share * length * direction,
                           point + (1.0 - share) * length * direction])


CROSSING_JOINTS = ('X', 'T', 'V', 'free')  # how each further wall of a crossing world is laid


def _draw_crossing(rng: np.random.Generator, radius_m: float) -> dict:
    """Draw 4 to 7 walls that cross and meet (X, T, V), one of them across the line of sight."""
    start, goal = _opposite_poses(rng)
    poses = np.array([start, goal])
    keep_clear = _keep_clear_m(radius_m)
    walls = [_sight_blocker(rng, start, goal)]
    count = int(rng.integers(4, 8))
    # The first two joints are an X and a T or V, so that every world has both kinds of meeting.
    joints = ['X', 'TV'[int(rng.integers(2))]]
    joints += [CROSSING_JOINTS[int(rng.integers(len(CROSSING_JOINTS)))]
               for _ in range(count - 1 - len(joints))]
    for joint in joints:
        for _ in range(50):
            if joint == 'free':
                wall = _random_segment(rng, (1.0, 3.0))
            else:
                wall = _joined_wall(rng, walls[int(rng.integers(len(walls)))], joint)
            if _inside_map(wall) and _far_from(poses, wall, keep_clear):
                walls.append(wall)
                break
        else:
            raise Redraw(f'no room for a {joint} wall')
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


def _lattice_line(rng: np.random.Generator, low_m: float, high_m: float, size_m: float,
                  narrowest_m: float) -> np.ndarray:
    """
    Return post centres along a line, ``size_m`` wide and drawn gaps apart, rounded to DECIMALS.

    The gaps are drawn from ``narrowest_m`` up by POST_GAP_SPREAD_M, and one of them between
    two posts is set to the narrowest, so that every line holds its narrowest passage. The first
    gap is measured from the surface at ``low_m``, and the line is then moved on by half of
    what is left before ``high_m``, so that it is centred and no end leaves a wide bypass.
    """
    most = int((high_m - low_m) // (size_m + narrowest_m)) + 1
    gaps = rng.uniform(narrowest_m, narrowest_m + POST_GAP_SPREAD_M, most)
    count = int(np.sum(low_m + np.cumsum(gaps + size_m) <= high_m))
    if count < 3:
        raise Redraw('no room for a lattice')
    gaps = gaps[:count]
    gaps[int(rng.integers(1, count))] = narrowest_m
    far_sides = low_m + np.cumsum(gaps + size_m)
    centres = far_sides - size_m / 2 + (high_m - far_sides[-1]) / 2
    return np.round(centres, DECIMALS)


def _draw_posts(rng: np.random.Generator, radius_m: float) -> dict:
    """
    Draw a field of round posts across the map between a start south and a goal north of it.

    Columns and rows lie drawn gaps apart, from the narrowest 2 r + POST_GAP_MARGIN_M (a few
    millimetres spare for rounding) up; the outer columns keep at least the narrowest gap from
    the border. A random share of the posts is taken out, but never the two beside the
    narrowest column gap in one row, nor the two beside the narrowest row gap in one column,
    so that the field keeps its narrowest passages.
    """
    narrowest = 2 * radius_m + POST_GAP_MARGIN_M + ROUNDING_SPARE_M
    extent = POST_LENGTH_M + POST_DIAMETER_M  # [m] a post from end to end along x
    border = POST_DIAMETER_M / 2  # [m] the outer walls are as thick as the posts
    columns = _lattice_line(rng, border, SIZE_M - border - narrowest, extent, narrowest)
    rows = _lattice_line(rng, rng.uniform(2.6, 3.2), 7.5, POST_DIAMETER_M, narrowest)
    keep = rng.random((len(columns), len(rows))) >= rng.uniform(0.15, 0.4)
    k = int(np.argmin(np.diff(columns)))
    keep[k:k + 2, int(rng.integers(len(rows)))] = True
    k = int(np.argmin(np.diff(rows)))
    keep[int(rng.integers(len(columns))), k:k + 2] = True
    posts = [[x - POST_LENGTH_M / 2, y, x + POST_LENGTH_M / 2, y]
             for i, x in enumerate(columns) for j, y in enumerate(rows) if keep[i, j]]
    start = np.array([rng.uniform(1.0, 9.0), rng.uniform(0.8, rows[0] - 1.0)])
    goal = np.array([rng.uniform(1.0, 9.0), rng.uniform(rows[-1] + 1.0, SIZE_M - 0.8)])
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    walls = [move(np.reshape(w, (2, 2))).ravel() for w in posts]
    return {'walls': [list(map(float, w)) for w in walls], 'wall_thickness': POST_DIAMETER_M,
            'route_clearance_m': POST_ROUTE_CLEARANCE_M, **_pose_entries(rng, start, goal)}


def _draw_zigzag(rng: np.random.Generator, radius_m: float) -> dict:
    """Draw 2 to 4 slanted baffles from alternate sides: a corridor that zig-zags to the goal."""
    count = int(rng.integers(2, 5))
    low, high = 2.2, 7.8  # [m] the band of baffles
    heights = low + (high - low) * (np.arange(count) + 0.5) / count
    slants = rng.uniform(-0.2, 0.2, count)  # [m] rise of each baffle's end over its root
    min_gap = min_gap_m(radius_m)
    openings = rng.uniform(min_gap + ROUNDING_SPARE_M, min_gap + 0.6, count)
    first_from_west = bool(rng.integers(2))
    baffles = []
    for k in range(count):
        if (k % 2 == 0) == first_from_west:
            baffles.append([0.0, heights[k], SIZE_M - openings[k], heights[k] + slants[k]])
        else:
            baffles.append([openings[k], heights[k] + slants[k], SIZE_M, heights[k]])
    start = np.array([rng.uniform(1.0, 9.0), rng.uniform(0.8, heights[0] - 1.0)])
    goal = np.array([rng.uniform(1.0, 9.0), rng.uniform(heights[-1] + 1.0, SIZE_M - 0.8)])
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    walls = [move(np.reshape(w, (2, 2))).ravel() for w in baffles]
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


FAR_DOOR_OFFSET_M = 3.0  # [m] least distance of the door centre from the line of sight


def _draw_far_door(rng: np.random.Generator, radius_m: float) -> dict:
    """Draw one wall across the map with a single door far off the line of sight."""
    wall_y = rng.uniform(4.0, 6.0)
    start = np.array([rng.uniform(1.0, 9.0), rng.uniform(0.9, wall_y - 1.6)])
    goal = np.array([rng.uniform(1.0, 9.0), rng.uniform(wall_y + 1.6, SIZE_M - 0.9)])
    sight_x = start[0] + (wall_y - start[1]) / (goal[1] - start[1]) * (goal[0] - start[0])
    min_gap = min_gap_m(radius_m)
    width = rng.uniform(min_gap + ROUNDING_SPARE_M, min_gap + 0.5)
    for _ in range(100):
        door = rng.uniform(0.8 + width / 2, SIZE_M - 0.8 - width / 2)
        if abs(door - sight_x) >= FAR_DOOR_OFFSET_M:
            break
    else:
        raise Redraw('the line of sight leaves no room for a far door')
    pieces = [[0.0, wall_y, door - width / 2, wall_y], [door + width / 2, wall_y, SIZE_M, wall_y]]
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    walls = [move(np.reshape(w, (2, 2))).ravel() for w in pieces]
    return {'walls': [list(map(float, w)) for w in walls], **_pose_entries(rng, start, goal)}


MAZE_CELLS = (4, 6)  # least and most cells along a side of a maze
MAZE_LOOPS = 3  # at most this many inner walls of a maze are taken out, to make loops


def _draw_maze(rng: np.random.Generator, radius_m: float) -> dict:
    """
    Draw a maze of n x n square cells (n in MAZE_CELLS) from one corner cell to the opposite.

    A perfect maze (a depth-first walk that knocks down the wall to each new cell), then up to
    MAZE_LOOPS more inner walls taken out, so that some mazes have two ways round a block;
    the standing walls of each grid line are drawn as runs. Every cell is wider than any robot
    the suites draw.
    """
    n = int(rng.integers(MAZE_CELLS[0], MAZE_CELLS[1] + 1))
    cell = SIZE_M / n
    east = np.ones((n, n), dtype=bool)  # the wall east of cell (i, j), i along x
    north = np.ones((n, n), dtype=bool)  # the wall north of cell (i, j)
    seen = np.zeros((n, n), dtype=bool)
    seen[0, 0] = True
    walk = [(0, 0)]
    while walk:
        i, j = walk[-1]
        unseen = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                  if 0 <= i + di < n and 0 <= j + dj < n and not seen[i + di, j + dj]]
        if not unseen:
            walk.pop()
            continue
        a, b = unseen[int(rng.integers(len(unseen)))]
        if a != i:
            east[min(a, i), j] = False
        else:
            north[i, min(b, j)] = False
        seen[a, b] = True
        walk.append((a, b))
    for _ in range(int(rng.integers(0, MAZE_LOOPS + 1))):
        inner = east[:-1, :] if rng.integers(2) else north[:, :-1]
        standing = np.argwhere(inner)
        if len(standing):
            inner[tuple(standing[int(rng.integers(len(standing)))])] = False
    walls = []
    for line in range(n - 1):
        for along, standing in ((0, east[line, :]), (1, north[:, line])):
            runs = np.diff(np.concatenate([[0], standing.astype(int), [0]]))
            for first, last in zip(np.flatnonzero(runs == 1), np.flatnonzero(runs == -1)):
                at, lo, hi = (line + 1) * cell, first * cell, last * cell
                walls.append([at, lo, at, hi] if along == 0 else [lo, at, hi, at])
    start, goal = np.array([cell / 2, cell / 2]), np.array([SIZE_M - cell / 2] * 2)
    move = _symmetry(rng)
    start, goal = move(start)[0], move(goal)[0]
    walls = [move(np.reshape(w, (2, 2))).ravel() for w in walls]
    return {'walls': [list(map(float, w)) for w in walls],
            **_pose_entries(rng, start, goal, heading_noise_deg=180.0)}


DRAWERS = {'clutter': _draw_clutter, 'trap': _draw_trap, 'gaps': _draw_gaps,
           'rooms': _draw_rooms, 'crossing': _draw_crossing, 'posts': _draw_posts,
           'zigzag': _draw_zigzag, 'far_door': _draw_far_door, 'maze': _draw_maze}
