"""
The simulated robot world: a pymunk space of wall capsules and a disk robot, and its lidar.

Walls are pymunk segment shapes, that is capsules: a centre line of the world widened by its
half-width on every side, with round ends (the same model as
:meth:`ehpf_ros.world.model.World.clearance`); a wall whose ends coincide (a post) is a pymunk
circle. The outer bounds are four more such walls. The robot
is a dynamic disk that is driven by setting its velocity before every step; the contact solver
stops it at a wall and lets it slide along, so that it never passes through one.

What changes in a world (:mod:`ehpf_ros.world.changes`) is in the space too: a moving disc is a
kinematic body put where its motion says at every step (it pushes the robot, nothing pushes
it); a door or attempt wall is a static capsule that is in the space while it is shut or
standing. A door does not shut on the robot: it stays open while the robot's disk overlaps it,
as an automatic door's safety sensor holds it.

States and units (REP 103): a pose is ``(x [m], y [m], yaw [rad])`` in the world frame, which
is also the ``odom`` frame; a velocity is ``(vx [m/s], vy [m/s], w [rad/s])`` in the robot's
own frame (x forward, y to the left). Simulated time is ``steps * dt``, so that a run is a pure
function of the command sequence and never of the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import pymunk

from ehpf_ros.world.model import point_segment_distance, Sensor, World, wrap_angle

ROBOT_MASS_KG = 1.0  # [kg]; walls are static, so the mass only scales internal impulses
COLLISION_SLOP_M = 0.0005  # [m] overlap pymunk tolerates; its default (0.1) is half a robot
MAX_TRAVEL_PER_SUBSTEP_M = 0.002  # [m] a pymunk step moves the robot at most this far, which
#                                  bounds how deep it can enter a wall before the solver acts
RANGE_MIN_M = 0.02  # [m] nearest range the lidar measures; nearer reads -inf


STANDING_SPEED_MPS = 1e-3  # [m/s] the robot drives slower than this: it stands still


class CollisionType(IntEnum):
    """pymunk collision types of the kinds of shapes."""

    ROBOT = 1
    WALL = 2  # walls, posts, doors and attempt walls
    MOVER = 3  # moving discs


ROBOT_CATEGORY = 0b1  # pymunk ShapeFilter category of the robot; rays ignore it
RAY_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ ROBOT_CATEGORY)


@dataclass(frozen=True)
class DriveLimits:
    """Speed and acceleration limits of the drive; ``holonomic`` lets it move sideways too."""

    max_linear_speed_mps: float = 0.5  # norm of (vx, vy) [m/s]
    max_angular_speed_radps: float = 2.0  # |w| [rad/s]
    max_linear_accel_mps2: float = 2.0  # norm of the change of (vx, vy) [m/s^2]
    max_angular_accel_radps2: float = 6.0  # [rad/s^2]
    holonomic: bool = False


def limit_velocity(current: tuple[float, float, float], command: tuple[float, float, float],
                   limits: DriveLimits, dt: float) -> tuple[float, float, float]:
    """
    Return the body velocity (vx, vy, w) after one step of dt towards the command.

    The command is first clipped to the speed limits (vy dropped unless holonomic), then the
    change from ``current`` is clipped to what the accelerations allow in dt. Plain floats:
    this runs once a physics step, where numpy's per-call cost would dominate.
    """
    vx, vy, w = command
    if not limits.holonomic:
        vy = 0.0
    vx, vy = _clip_norm(vx, vy, limits.max_linear_speed_mps)
    w = min(max(w, -limits.max_angular_speed_radps), limits.max_angular_speed_radps)
    dvx, dvy = _clip_norm(vx - current[0], vy - current[1], limits.max_linear_accel_mps2 * dt)
    max_dw = limits.max_angular_accel_radps2 * dt
    dw = min(max(w - current[2], -max_dw), max_dw)
    return current[0] + dvx, current[1] + dvy, current[2] + dw


def _clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(x, y)
    return (x * limit / norm, y * limit / norm) if norm > limit else (x, y)


class PhysicsWorld:
    """
    A pymunk space built from a :class:`World`: static wall capsules, the disk robot, contacts.

    ``contacts`` counts, in the current attempt, the times the robot began to touch a wall or
    a moving disc after touching none (touching two walls at a corner is one contact), except
    that ``struck`` counts the times a moving disc began to touch it while neither its drive
    nor its command moved it towards the disc (by :data:`STANDING_SPEED_MPS` or more): it
    stood, turned on the spot or drove away, and the disc ran into it, a contact it did not
    cause. :meth:`reset` starts a new attempt.
    """

    def __init__(self, world: World, dt: float, limits: DriveLimits = DriveLimits(),
                 start_time_s: float = 0.0, start_pose=None):
        if not dt > 0.0:
            raise ValueError(f'physics time step must be positive, got {dt}')
        self.world = world
        self.dt = dt  # [s]
        self.limits = limits
        self.start_time_s = start_time_s  # [s] simulated time at construction
        self.steps = 0
        self.attempt = 1
        self.attempt_start_s = start_time_s
        self.contacts = 0
        self.struck = 0
        self.segments = world.segments(include_bounds=True)  # (N, 4) centre lines [m]
        self.half_widths_m = world.half_widths(include_bounds=True)  # (N,) their radii [m]
        self._command = (0.0, 0.0, 0.0)  # (vx, vy, w) asked for, body frame
        self._drive = (0.0, 0.0, 0.0)  # (vx, vy, w) the drive delivers, body frame
        self._substep_s = dt  # [s] length of the last pymunk step
        self._touching: set[pymunk.Shape] = set()

        self.space = pymunk.Space()
        self.space.collision_slop = COLLISION_SLOP_M
        for segment, half_width in zip(self.segments, self.half_widths_m):
            self.space.add(self._wall_shape(segment, half_width))
        radius = world.robot_radius_m
        self.body = pymunk.Body(ROBOT_MASS_KG, pymunk.moment_for_circle(ROBOT_MASS_KG, 0, radius))
        self.robot = pymunk.Circle(self.body, radius)
        self.robot.friction, self.robot.elasticity = 0.0, 0.0
        self.robot.collision_type = CollisionType.ROBOT
        self.robot.filter = pymunk.ShapeFilter(categories=ROBOT_CATEGORY)
        self.space.add(self.body, self.robot)
        self.space.on_collision(CollisionType.ROBOT, CollisionType.WALL,
                                begin=self._on_touch, separate=self._on_release)
        self.space.on_collision(CollisionType.ROBOT, CollisionType.MOVER,
                                begin=self._on_touch, separate=self._on_release)
        # Doors, then attempt walls; in the space while they stand (_move_changes).
        self._changing = [self._wall_shape(wall, world.wall_thickness_m / 2)
                          for wall in world.changes.all_walls()]
        self._movers = []
        for disc in world.changes.moving:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            shape = pymunk.Circle(body, disc.radius_m)
            shape.friction, shape.elasticity = 0.0, 0.0
            shape.collision_type = CollisionType.MOVER
            self.space.add(body, shape)
            self._movers.append((disc, body))
        self._place_at(world.start if start_pose is None else start_pose)
        self._move_changes()

    def _wall_shape(self, segment, half_width: float) -> pymunk.Shape:
        """Return a static wall capsule (a circle if its ends coincide), not yet in the space."""
        x1, y1, x2, y2 = (float(v) for v in segment)
        if x1 == x2 and y1 == y2:
            wall = pymunk.Circle(self.space.static_body, half_width, (x1, y1))
        else:
            wall = pymunk.Segment(self.space.static_body, (x1, y1), (x2, y2), half_width)
        wall.friction, wall.elasticity = 0.0, 0.0
        wall.collision_type = CollisionType.WALL
        return wall

    def wall_geometry(self) -> WallGeometry:
        """Return the walls that never change as the ray caster needs them."""
        return WallGeometry.of(self.segments, self.half_widths_m)

    @property
    def attempt_time_s(self) -> float:
        """Return the simulated time [s] since the current attempt started."""
        return self.time_s - self.attempt_start_s

    def changing_capsules(self) -> tuple[np.ndarray, np.ndarray] | None:
        """
        Return what stands of the world's changes now, or None for a world that never changes.

        (N, 4) centre lines [m] (a disc's two ends at its centre) and their (N,) half-widths [m]:
        the shut doors, the standing attempt walls and the moving discs.
        """
        if not self.world.changes:
            return None
        shapes = [s for s in self._changing if s.space is not None]
        segments = [(*s.a, *s.b) for s in shapes]
        half_widths = [s.radius for s in shapes]
        for disc, body in self._movers:
            x, y = body.position
            segments.append((x, y, x, y))
            half_widths.append(disc.radius_m)
        return np.array(segments, float).reshape(-1, 4), np.array(half_widths, float)

    def changing_geometry(self) -> WallGeometry | None:
        """Return :meth:`changing_capsules` as the ray caster needs them, or None."""
        capsules = self.changing_capsules()
        return None if capsules is None else WallGeometry.of(*capsules)

    def _move_changes(self):
        """Put the moving discs, doors and attempt walls where the attempt's time says."""
        if not self.world.changes:
            return
        t = self.attempt_time_s
        for shape, stands in zip(self._changing, self.world.changes.standing(self.attempt, t)):
            if stands and shape.space is None:
                if not self._on_robot(shape):
                    self.space.add(shape)
            elif not stands and shape.space is not None:
                self._touching.discard(shape)
                self.space.remove(shape)
        for disc, body in self._movers:
            body.position = tuple(disc.position(t))
            body.velocity = tuple(disc.velocity_at(t))
            self.space.reindex_shapes_for_body(body)

    def _on_robot(self, shape: pymunk.Shape) -> bool:
        """Tell whether a capsule out of the space would overlap the robot's disk."""
        if isinstance(shape, pymunk.Segment):
            a, b = np.array(shape.a), np.array(shape.b)
        else:
            a = b = np.array(shape.offset)
        centre = np.array(self.body.position)
        distance = point_segment_distance(centre[None], np.concatenate([a, b])[None])[0, 0]
        return distance < shape.radius + self.robot.radius

    @property
    def time_s(self) -> float:
        """Return the simulated time [s]: start_time_s plus the steps (:meth:`reset` keeps it)."""
        return self.start_time_s + self.steps * self.dt

    @property
    def pose(self) -> np.ndarray:
        """Return the true planar pose in the world frame: x, y, yaw wrapped to [-pi, pi)."""
        x, y = self.body.position
        return np.array([x, y, wrap_angle(self.body.angle)])

    @property
    def velocity(self) -> np.ndarray:
        """Return the body-frame vx, vy, w after the last step, contacts included."""
        # Velocities are set at the heading of mid-step (see _drive_body): undo that turn.
        heading = self.body.angle + 0.5 * self.body.angular_velocity * self._substep_s
        c, s = math.cos(heading), math.sin(heading)
        vx, vy = self.body.velocity
        return np.array([c * vx + s * vy, -s * vx + c * vy, self.body.angular_velocity])

    @property
    def command(self) -> np.ndarray:
        """Return the body-frame velocity (vx, vy, w) currently asked for."""
        return np.array(self._command)

    @property
    def touching(self) -> bool:
        """Tell whether the robot touches a wall now."""
        return bool(self._touching)

    def set_command(self, vx: float, w: float, vy: float = 0.0):
        """Ask for a body-frame velocity; the drive limits apply when stepping."""
        self._command = (float(vx), float(vy), float(w))

    def stop(self):
        """Ask for zero velocity (the drive decelerates within its limits)."""
        self._command = (0.0, 0.0, 0.0)

    def step(self, count: int = 1):
        """
        Advance ``count`` physics steps of dt under the current command.

        A velocity the drive reaches in one step moves the robot from the next step on (pymunk
        moves a body before it integrates forces): a lag of one step.
        """
        body = self.body
        for _ in range(count):
            self._drive = limit_velocity(self._drive, self._command, self.limits, self.dt)
            vx, vy, w = self._drive
            substeps = self._substeps(math.hypot(vx, vy) * self.dt)
            h = self._substep_s = self.dt / substeps
            for _ in range(substeps):
                # A pymunk step first moves the body with the velocity the solver left it in,
                # then integrates forces into the velocity, then solves the contacts. So the
                # drive is a force that brings the velocity to the command just before the
                # solver, which can then take away the part that would push into a wall (the
                # robot slides instead of entering it), and the next step moves with that.
                # The heading at mid-move makes the straight move the chord of the true arc.
                omega = body.angular_velocity
                mid = body.angle + omega * h + 0.5 * w * h
                c, s = math.cos(mid), math.sin(mid)
                v0x, v0y = body.velocity
                body.force = (self._mass_per_step(h) * (c * vx - s * vy - v0x),
                              self._mass_per_step(h) * (s * vx + c * vy - v0y))
                body.torque = body.moment * (w - omega) / h
                self.space.step(h)
            self.steps += 1
            self._move_changes()

    def _substeps(self, travel_m: float) -> int:
        # Short moves keep the robot from entering a wall deeper than MAX_TRAVEL_PER_SUBSTEP_M
        # before the solver sees it; they are needed only when a wall is within reach.
        if travel_m <= MAX_TRAVEL_PER_SUBSTEP_M:
            return 1
        reach = self.world.robot_radius_m + travel_m + MAX_TRAVEL_PER_SUBSTEP_M
        if self.space.point_query_nearest(self.body.position, reach, RAY_FILTER) is None:
            return 1
        return math.ceil(travel_m / MAX_TRAVEL_PER_SUBSTEP_M)

    @staticmethod
    def _mass_per_step(h: float) -> float:
        return ROBOT_MASS_KG / h

    def reset(self) -> int:
        """Put the robot back at the start, at rest, start a new attempt; return its number."""
        self._command = (0.0, 0.0, 0.0)
        self._drive = (0.0, 0.0, 0.0)
        self._place_at(self.world.start)
        self.contacts = 0
        self.struck = 0
        self.attempt += 1
        self.attempt_start_s = self.time_s
        self._move_changes()
        return self.attempt

    def _place_at(self, pose):
        x, y, yaw = (float(v) for v in pose)
        self.body.position = (x, y)
        self.body.angle = yaw
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(self.body)

    def _on_touch(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data):
        if not self._touching:
            other = arbiter.shapes[1]
            if other.collision_type == CollisionType.MOVER and not self._closing_on(other):
                self.struck += 1
            else:
                self.contacts += 1
        self._touching.add(arbiter.shapes[1])

    def _closing_on(self, shape: pymunk.Shape) -> bool:
        """Whether the robot drives towards ``shape``'s body (or is commanded to)."""
        towards = np.asarray(shape.body.position) - np.asarray(self.body.position)
        towards /= max(float(np.hypot(*towards)), 1e-12)
        c, s = math.cos(self.body.angle), math.sin(self.body.angle)
        for vx, vy, _ in (self._drive, self._command):
            if (c * vx - s * vy) * towards[0] + (s * vx + c * vy) * towards[1] \
                    >= STANDING_SPEED_MPS:
                return True
        return False

    def _on_release(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data):
        self._touching.discard(arbiter.shapes[1])


def beam_angles(sensor: Sensor) -> np.ndarray:
    """
    Return the beam angles [rad] relative to the heading, in increasing order.

    A full circle spreads the beams over [-pi, pi) at 2 pi / beams; a smaller field of view
    spans [-fov/2, fov/2] with both ends included (181 beams over 180 deg: one per degree).
    """
    if sensor.full_circle:
        return -math.pi + 2.0 * math.pi * np.arange(sensor.beams) / sensor.beams
    return np.linspace(-sensor.fov_rad / 2.0, sensor.fov_rad / 2.0, sensor.beams)


def beam_increment(sensor: Sensor) -> float:
    """Return the angle [rad] between neighbouring beams."""
    if sensor.full_circle:
        return 2.0 * math.pi / sensor.beams
    return sensor.fov_rad / (sensor.beams - 1)


@dataclass(frozen=True)
class WallGeometry:
    """
    Wall capsules as the ray caster needs them: two sides and two round ends each.

    A capsule whose ends coincide (a post) has no sides and one round end.
    """

    side_starts: np.ndarray  # (S, 2) start of each straight side [m]
    side_edges: np.ndarray  # (S, 2) side vector, start to end [m]
    side_boxes: np.ndarray  # (S, 4) xmin, ymin, xmax, ymax of each side [m]
    cap_centres: np.ndarray  # (C, 2) centre of each round end [m]
    cap_radii: np.ndarray  # (C,) radius of each round end: its wall's half-width [m]

    @classmethod
    def of(cls, segments: np.ndarray, half_widths_m) -> WallGeometry:
        """Build it from (N, 4) centre lines x1, y1, x2, y2 and their half-widths (or one)."""
        segments = np.asarray(segments, float).reshape(-1, 4)
        half = np.broadcast_to(np.asarray(half_widths_m, float), (len(segments),))
        a, b = segments[:, :2], segments[:, 2:]
        edge = b - a
        long = np.any(edge != 0.0, axis=1)
        a, b, edge, side_half = a[long], b[long], edge[long], half[long]
        unit = edge / np.linalg.norm(edge, axis=1, keepdims=True)
        offset = side_half[:, None] * np.column_stack([-unit[:, 1], unit[:, 0]])
        starts = np.vstack([a + offset, a - offset])
        ends = np.vstack([b + offset, b - offset])
        posts = segments[~long, :2]
        return cls(side_starts=starts, side_edges=ends - starts,
                   side_boxes=np.hstack([np.minimum(starts, ends), np.maximum(starts, ends)]),
                   cap_centres=np.vstack([a, b, posts]),
                   cap_radii=np.concatenate([side_half, side_half, half[~long]]))


def cast_rays(origin: np.ndarray, angles: np.ndarray, walls: WallGeometry,
              max_range_m: float) -> np.ndarray:
    """
    Return the distance [m] along each world-frame ray angle to the first wall, +inf if none.

    Vectorised over rays x wall parts; parts whose bounding box lies out of range are skipped.
    The origin must lie outside every wall (the robot's centre always does); a distance beyond
    ``max_range_m`` reads +inf (REP 117).
    """
    ox, oy = float(origin[0]), float(origin[1])
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]  # (R, 1)
    nearest = np.full(len(angles), np.inf)
    near_side = _boxes_overlap(walls.side_boxes, ox, oy, max_range_m)
    near_cap = np.all(np.abs(walls.cap_centres - (ox, oy))
                      <= max_range_m + walls.cap_radii[:, None], axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        # Straight sides: o + t d = p + s e with t >= 0 and 0 <= s <= 1 (NaN for parallels
        # fails every comparison, and a ray along a side meets the round end first).
        px = walls.side_starts[near_side, 0] - ox
        py = walls.side_starts[near_side, 1] - oy
        ex, ey = walls.side_edges[near_side, 0], walls.side_edges[near_side, 1]
        denominator = dx * ey - dy * ex
        t = (px * ey - py * ex) / denominator
        s = (px * dy - py * dx) / denominator
        hit = (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
        if hit.size:
            nearest = np.minimum(nearest, np.where(hit, t, np.inf).min(axis=1))
        # Round ends: the nearer root of |o + t d - c| = r.
        wx = walls.cap_centres[near_cap, 0] - ox
        wy = walls.cap_centres[near_cap, 1] - oy
        along = wx * dx + wy * dy
        radii = walls.cap_radii[near_cap]
        t = along - np.sqrt(along * along - (wx * wx + wy * wy - radii * radii))
        if t.size:
            nearest = np.minimum(nearest, np.where(t >= 0.0, t, np.inf).min(axis=1))
    return np.where(nearest <= max_range_m, nearest, np.inf)


def _boxes_overlap(boxes: np.ndarray, x: float, y: float, half_size: float) -> np.ndarray:
    return ((boxes[:, 0] <= x + half_size) & (boxes[:, 2] >= x - half_size)
            & (boxes[:, 1] <= y + half_size) & (boxes[:, 3] >= y - half_size))


def cast_rays_pymunk(space: pymunk.Space, origin: np.ndarray, angles: np.ndarray,
                     max_range_m: float) -> np.ndarray:
    """
    Return the distances of :func:`cast_rays` with one pymunk segment query a ray.

    Kept for bench/sim_bench.py: it is 6 to 9 times slower, and from an origin in line with a
    wall, within half its thickness of the line (a robot in a doorway), Chipmunk's query
    misses that wall's round end. The product casts with :func:`cast_rays`.
    """
    x, y = float(origin[0]), float(origin[1])
    ranges = np.full(len(angles), np.inf)
    for i, angle in enumerate(angles):
        end = (x + max_range_m * math.cos(angle), y + max_range_m * math.sin(angle))
        hit = space.segment_query_first((x, y), end, 0.0, RAY_FILTER)
        if hit is not None:
            ranges[i] = hit.alpha * max_range_m
    return ranges


SPURIOUS_STREAM = 4  # the lidar's spurious returns draw from (seed, this)


class Lidar:
    """
    A planar lidar at the robot's centre: the world's range, field of view and beam count.

    Readings follow REP 117 (:func:`reported_ranges`): ``-inf`` nearer than ``range_min_m``,
    ``+inf`` no return up to the range. ``noise_std_m`` adds seeded Gaussian noise to every
    return, which may push it out of those limits; ``dropout_probability`` turns a beam into NaN
    (an invalid reading); ``spurious_probability`` gives a beam a spurious return (dust, a
    glint, a reflection), anywhere between ``range_min_m`` and what it would have seen (its
    range where it saw nothing). All may be changed between scans; the random streams depend
    only on ``seed`` and the scan count, the spurious returns' on a stream of their own.
    """

    def __init__(self, sensor: Sensor, walls: WallGeometry, noise_std_m: float = 0.0,
                 dropout_probability: float = 0.0, seed: int = 0,
                 range_min_m: float = RANGE_MIN_M, spurious_probability: float = 0.0):
        self.sensor = sensor
        self.walls = walls
        self.noise_std_m = noise_std_m
        self.dropout_probability = dropout_probability
        self.spurious_probability = spurious_probability
        self.range_min_m = range_min_m
        self.angles = beam_angles(sensor)  # relative to the heading [rad]
        self._rng = np.random.default_rng(seed)
        self._spurious_rng = np.random.default_rng((seed, SPURIOUS_STREAM))

    @property
    def range_max_m(self) -> float:
        """Return the largest range [m] a return can have."""
        return self.sensor.range_m

    def scan(self, pose: np.ndarray, changing: WallGeometry | None = None) -> np.ndarray:
        """
        Return the ranges [m] seen from pose (x, y, yaw), beam order as :attr:`angles`.

        ``changing`` adds what stands of a changing world now
        (:meth:`PhysicsWorld.changing_geometry`) to the walls that never change.
        """
        angles = pose[2] + self.angles
        ranges = cast_rays(pose[:2], angles, self.walls, self.sensor.range_m)
        if changing is not None:
            ranges = np.minimum(ranges, cast_rays(pose[:2], angles, changing,
                                                  self.sensor.range_m))
        # Draw both every scan, so that the stream does not depend on the settings.
        noise = self._rng.standard_normal(ranges.shape)
        dropped = self._rng.random(ranges.shape) < self.dropout_probability
        if self.noise_std_m > 0.0:
            hit = np.isfinite(ranges)
            ranges[hit] += self.noise_std_m * noise[hit]
        spurious = self._spurious_rng.random(ranges.shape) < self.spurious_probability
        where = self._spurious_rng.random(ranges.shape)
        if spurious.any():
            seen = np.minimum(ranges[spurious], self.sensor.range_m)
            ranges[spurious] = self.range_min_m + where[spurious] * np.maximum(
                seen - self.range_min_m, 0.0)
        ranges = reported_ranges(ranges, self.range_min_m, self.sensor.range_m)
        ranges[dropped] = np.nan
        return ranges


def reported_ranges(distances: np.ndarray, range_min_m: float, range_max_m: float) -> np.ndarray:
    """
    Return distances [m] as a lidar reports them by REP 117: -inf, +inf, NaN kept.

    A distance below ``range_min_m`` is ``-inf`` (something is there, too close to measure) and
    one beyond ``range_max_m`` is ``+inf`` (no return within range). Clipped to the limits
    instead, they would be returns at distances nothing was measured at: a reading of
    ``range_min`` is a wall touching the sensor to every consumer.
    """
    ranges = np.array(distances, dtype=float)
    ranges[ranges < range_min_m] = -np.inf
    ranges[ranges > range_max_m] = np.inf
    return ranges


class Odometer:
    """
    The robot's own estimate of its pose: the true motion dead-reckoned with errors, seeded.

    Every physics step the true motion (body frame) is counted with a scale error
    (``scale_error`` 0.02 counts 2 % more than was driven) and a heading drift of
    ``yaw_drift_rad_per_m`` per metre driven, so that the estimate drifts from the truth as
    wheel odometry does; :meth:`reading` adds white Gaussian noise (``noise_std_m`` on x and y,
    ``noise_std_rad`` on the yaw) that does not accumulate. :meth:`relocalise` puts the
    estimate on a known pose (the start of an attempt). While there is neither drift nor noise,
    the estimate is the true pose itself, bit for bit. The random stream depends only on
    ``seed`` and the number of readings, never on the settings, which may change at any time.
    """

    def __init__(self, seed: int = 0, scale_error: float = 0.0, yaw_drift_rad_per_m: float = 0.0,
                 noise_std_m: float = 0.0, noise_std_rad: float = 0.0):
        self.scale_error = scale_error
        self.yaw_drift_rad_per_m = yaw_drift_rad_per_m
        self.noise_std_m = noise_std_m
        self.noise_std_rad = noise_std_rad
        self._rng = np.random.default_rng(seed)
        self._estimate: np.ndarray | None = None  # None: equal to the true pose so far

    @property
    def drifts(self) -> bool:
        """Tell whether the motion is counted with an error."""
        return self.scale_error != 0.0 or self.yaw_drift_rad_per_m != 0.0

    def advance(self, before: np.ndarray, after: np.ndarray):
        """Count one step's true motion, from pose ``before`` to pose ``after`` (world frame)."""
        if self._estimate is None and not self.drifts:
            return
        if self._estimate is None:
            self._estimate = np.array(before, dtype=float)
        c, s = math.cos(before[2]), math.sin(before[2])
        dx, dy = after[0] - before[0], after[1] - before[1]
        forward, left = c * dx + s * dy, -s * dx + c * dy  # the motion in the body frame
        turn = wrap_angle(after[2] - before[2]) + self.yaw_drift_rad_per_m * math.hypot(dx, dy)
        forward, left = (1.0 + self.scale_error) * forward, (1.0 + self.scale_error) * left
        x, y, yaw = self._estimate
        c, s = math.cos(yaw), math.sin(yaw)
        self._estimate = np.array([x + c * forward - s * left, y + s * forward + c * left,
                                   wrap_angle(yaw + turn)])

    def estimate(self, true_pose: np.ndarray) -> np.ndarray:
        """Return the dead-reckoned pose without the white noise (the true one if no drift)."""
        if self._estimate is None:
            return np.array(true_pose, dtype=float)
        return self._estimate.copy()

    def reading(self, true_pose: np.ndarray) -> np.ndarray:
        """Return the pose the odometry reports now: the estimate plus white noise."""
        noise = self._rng.standard_normal(3)  # drawn every time: the stream is the settings'
        pose = self.estimate(true_pose)
        if self.noise_std_m == 0.0 and self.noise_std_rad == 0.0:
            return pose
        return np.array([pose[0] + self.noise_std_m * noise[0],
                         pose[1] + self.noise_std_m * noise[1],
                         wrap_angle(pose[2] + self.noise_std_rad * noise[2])])

    def relocalise(self, pose: np.ndarray):
        """Put the estimate on ``pose`` (known, as the start of an attempt is)."""
        self._estimate = None if not self.drifts else np.array(pose, dtype=float)


class MessageLoss:
    """Seeded loss of messages: each one is lost with ``probability``, independently."""

    def __init__(self, seed: int, probability: float = 0.0):
        self.probability = probability
        self.lost = 0
        self._rng = np.random.default_rng(seed)

    def drop(self) -> bool:
        """Tell whether the next message is lost (a draw every call, whatever the setting)."""
        lost = bool(self._rng.random() < self.probability)
        self.lost += lost
        return lost
