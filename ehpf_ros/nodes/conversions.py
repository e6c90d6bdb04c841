"""
Every conversion between numpy / core types and ROS messages, in one place.

Each message field is read or written here and nowhere else. Units follow REP 103 (metres,
radians, seconds); a planar pose is ``(x, y, yaw)``, a body-frame velocity ``(vx, vy, w)``.
Times are simulated seconds, turned into ``builtin_interfaces/Time`` stamps here.
"""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (Point, Pose, PoseArray, PoseStamped, Quaternion,
                               TransformStamped, Twist)
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool, UInt32
from visualization_msgs.msg import Marker, MarkerArray

from ehpf_ros.planning.status import PlannerState, PlannerStatus, STATUS_NAME

NANOSECONDS_PER_SECOND = 1_000_000_000
STAMP_SECONDS = (-2 ** 31, 2 ** 31 - 1)  # builtin_interfaces/Time.sec is an int32
# Most beams a LaserScan may declare by its angles: ten times the most a world's sensor has,
# so that a scan with a wrong declaration is refused with its count, yet the angles of a
# declaration such as increment 1e-45 rad are never allocated.
MAX_DECLARED_BEAMS = 1_000_000
# [rad] finest angle_increment a LaserScan may declare: a hundred times finer than the finest
# lidars (about 1e-4 rad), so no real sensor is refused, while beams 1e-20 rad apart, which
# leave the sensed region without an area and q_p without a finite position, are.
MIN_ANGLE_INCREMENT_RAD = 1e-6


def stamp_from_seconds(seconds: float) -> Time:
    """Return the stamp of a time in seconds (rounded to the nanosecond); ValueError if none."""
    if not (math.isfinite(seconds) and STAMP_SECONDS[0] <= seconds < STAMP_SECONDS[1] + 1):
        raise ValueError(f'no builtin_interfaces/Time for {seconds!r} s: a stamp needs a '
                         f'finite time in [{STAMP_SECONDS[0]}, {STAMP_SECONDS[1] + 1}) s')
    nanoseconds = round(seconds * NANOSECONDS_PER_SECOND)
    sec, nanosec = divmod(nanoseconds, NANOSECONDS_PER_SECOND)
    return Time(sec=sec, nanosec=nanosec)


def seconds_from_stamp(stamp: Time) -> float:
    """Return a stamp as seconds."""
    return stamp.sec + stamp.nanosec / NANOSECONDS_PER_SECOND


def nanoseconds_from_stamp(stamp: Time) -> int:
    """Return a stamp as integer nanoseconds: an exact key to match messages of one instant."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def clock_message(seconds: float) -> Clock:
    """Return the /clock message of a simulated time [s]."""
    return Clock(clock=stamp_from_seconds(seconds))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Return the quaternion of a rotation by yaw [rad] about z; NaN in z, w for no finite yaw."""
    if not math.isfinite(yaw):  # math.sin(inf) raises: an unknown orientation is NaN
        return Quaternion(x=0.0, y=0.0, z=math.nan, w=math.nan)
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def yaw_from_quaternion(q: Quaternion) -> float:
    """Return the yaw [rad] about z of a quaternion (the planar part of the rotation)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def laser_scan_message(ranges: np.ndarray, stamp_s: float, frame_id: str, angle_min: float,
                       angle_increment: float, range_min: float, range_max: float,
                       scan_time: float = 0.0) -> LaserScan:
    """
    Return a LaserScan of ``ranges`` [m], beam i at ``angle_min + i * angle_increment``.

    -inf means too close to measure, +inf no return within range and NaN an invalid reading
    (REP 117); they pass as they are. All beams are taken at the same instant
    (``time_increment`` 0).
    """
    ranges = np.asarray(ranges, dtype=np.float32)
    msg = LaserScan()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min + (len(ranges) - 1) * angle_increment)
    msg.time_increment = 0.0
    msg.scan_time = float(scan_time)
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    # An array.array is taken as it is; a numpy array is checked element by element (30x).
    msg.ranges = array.array('f', ranges.tobytes())
    return msg


def ranges_from_scan(msg: LaserScan) -> np.ndarray:
    """Return the ranges [m] of a LaserScan as a float64 array (-inf, +inf and NaN kept)."""
    return np.asarray(msg.ranges, dtype=float)


def scan_range_limits(msg: LaserScan) -> tuple[float, float]:
    """Return (range_min, range_max) [m] of a LaserScan: 0 and inf where not positive finite."""
    low = msg.range_min if math.isfinite(msg.range_min) and msg.range_min > 0.0 else 0.0
    high = msg.range_max if math.isfinite(msg.range_max) and msg.range_max > 0.0 else math.inf
    return float(low), float(high)


def scan_increment(msg: LaserScan) -> float:
    """Return the angle [rad] between neighbouring beams of a LaserScan."""
    return float(msg.angle_increment)


def frame_of(msg) -> str:
    """Return the frame_id of a stamped message's header."""
    return msg.header.frame_id


def odometry_frames(msg: Odometry) -> tuple[str, str]:
    """Return (frame_id, child_frame_id) of an Odometry: the odom frame and the base frame."""
    return msg.header.frame_id, msg.child_frame_id


def odometry_message(pose: np.ndarray, velocity: np.ndarray, stamp_s: float,
                     frame_id: str = 'odom', child_frame_id: str = 'base_link') -> Odometry:
    """Return the Odometry of a pose (x, y, yaw) in frame_id and a body velocity (vx, vy, w)."""
    x, y, yaw = (float(v) for v in pose)
    vx, vy, w = (float(v) for v in velocity)
    msg = Odometry()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation = quaternion_from_yaw(yaw)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = vx, vy
    msg.twist.twist.angular.z = w
    return msg


def pose_from_odometry(msg: Odometry) -> np.ndarray:
    """Return the planar pose (x, y, yaw) of an Odometry message."""
    p = msg.pose.pose
    return np.array([p.position.x, p.position.y, yaw_from_quaternion(p.orientation)])


def velocity_from_odometry(msg: Odometry) -> np.ndarray:
    """Return the body-frame velocity (vx, vy, w) of an Odometry message."""
    t = msg.twist.twist
    return np.array([t.linear.x, t.linear.y, t.angular.z])


def transform_message(pose: np.ndarray, stamp_s: float, frame_id: str = 'odom',
                      child_frame_id: str = 'base_link') -> TransformStamped:
    """Return the transform frame_id -> child_frame_id of a planar pose (x, y, yaw)."""
    x, y, yaw = (float(v) for v in pose)
    msg = TransformStamped()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.transform.translation.x, msg.transform.translation.y = x, y
    msg.transform.rotation = quaternion_from_yaw(yaw)
    return msg


def pose_from_transform(msg: TransformStamped) -> np.ndarray:
    """Return the planar pose (x, y, yaw) of a TransformStamped (child in parent)."""
    t = msg.transform
    return np.array([t.translation.x, t.translation.y, yaw_from_quaternion(t.rotation)])


def twist_message(vx: float, w: float, vy: float = 0.0) -> Twist:
    """Return the Twist of a body velocity: forward vx [m/s], turn w [rad/s], sideways vy."""
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(w)
    return msg


def velocity_from_twist(msg: Twist) -> tuple[float, float, float]:
    """Return (vx, vy, w) of a Twist; the other three fields do not apply to a planar robot."""
    return msg.linear.x, msg.linear.y, msg.angular.z


def twist_is_finite(msg: Twist) -> bool:
    """Tell whether all six fields of a Twist are finite numbers."""
    return all(math.isfinite(v) for v in (msg.linear.x, msg.linear.y, msg.linear.z,
                                          msg.angular.x, msg.angular.y, msg.angular.z))


def count_message(count: int) -> UInt32:
    """Return a UInt32 of a count."""
    return UInt32(data=int(count))


def flag_message(value: bool) -> Bool:
    """Return a Bool of a setting that is on or off."""
    return Bool(data=bool(value))


WALL_GREY = (0.3, 0.3, 0.3)  # RGB of the walls that never change
CHANGING_ORANGE = (1.0, 0.5, 0.0)  # RGB of what moves or changes


def wall_markers(segments: np.ndarray, widths_m, stamp_s: float,
                 frame_id: str = 'odom', namespace: str = 'walls',
                 color=WALL_GREY) -> MarkerArray:
    """
    Return a MarkerArray drawing wall centre lines (N, 4) [m] of the given widths (or one).

    One LINE_LIST marker per width of the walls drawn, one SPHERE_LIST per width of the posts
    (walls whose two ends coincide), ids counting up from 0 in order of width.
    """
    segments = np.asarray(segments, float).reshape(-1, 4)
    widths = np.broadcast_to(np.asarray(widths_m, float), (len(segments),))
    post = np.all(segments[:, :2] == segments[:, 2:], axis=1)
    markers = []
    for width in np.unique(widths):
        for kind, pick in ((Marker.LINE_LIST, ~post), (Marker.SPHERE_LIST, post)):
            chosen = segments[pick & (widths == width)]
            if len(chosen) == 0:
                continue
            marker = Marker()
            marker.header.stamp = stamp_from_seconds(stamp_s)
            marker.header.frame_id = frame_id
            marker.ns = namespace
            marker.id = len(markers)
            marker.type = kind
            marker.action = Marker.ADD
            marker.pose.orientation.w = 1.0
            marker.scale.x = float(width)  # line width, or sphere diameter [m]
            if kind == Marker.SPHERE_LIST:
                marker.scale.y = marker.scale.z = float(width)
                chosen = chosen[:, :2]
            marker.color.r, marker.color.g, marker.color.b = (float(c) for c in color)
            marker.color.a = 1.0
            marker.points = [Point(x=float(x), y=float(y), z=0.0)
                             for x, y in chosen.reshape(-1, 2)]
            markers.append(marker)
    return MarkerArray(markers=markers)


def changing_markers(segments: np.ndarray, widths_m, stamp_s: float,
                     frame_id: str = 'map') -> MarkerArray:
    """
    Return a MarkerArray of what stands of a changing world now: shut doors, discs, walls.

    A DELETEALL marker of the namespace ``changing`` goes first, so that a door that opened
    or a disc that moved on leaves nothing behind in RViz.
    """
    clear = Marker()
    clear.header.stamp = stamp_from_seconds(stamp_s)
    clear.header.frame_id = frame_id
    clear.ns = 'changing'
    clear.action = Marker.DELETEALL
    markers = wall_markers(segments, widths_m, stamp_s, frame_id, 'changing', CHANGING_ORANGE)
    markers.markers.insert(0, clear)
    return markers


def segments_from_markers(msg: MarkerArray) -> np.ndarray:
    """Return the (N, 4) segments x1, y1, x2, y2 drawn by the LINE_LIST markers of an array."""
    points = [(p.x, p.y) for m in msg.markers if m.type == Marker.LINE_LIST for p in m.points]
    return np.array(points, dtype=float).reshape(-1, 4)


# --- planner and optimiser messages ---------------------------------------------------------

def path_message(points: np.ndarray, stamp_s: float, frame_id: str = 'odom') -> Path:
    """Return a nav_msgs/Path through (x, y) points, each pose facing the next point."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    msg = Path()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    headings = np.zeros(len(points))
    if len(points) > 1:
        steps = np.diff(points, axis=0)
        headings[:-1] = np.arctan2(steps[:, 1], steps[:, 0])
        headings[-1] = headings[-2]
    for (x, y), yaw in zip(points.tolist(), headings.tolist()):
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position = Point(x=x, y=y, z=0.0)
        pose.pose.orientation = quaternion_from_yaw(yaw)
        msg.poses.append(pose)
    return msg


def points_from_path(msg: Path) -> np.ndarray:
    """Return the (N, 2) positions of a nav_msgs/Path."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses],
                    dtype=float).reshape(-1, 2)


def pose_array_message(points: np.ndarray, stamp_s: float, frame_id: str = 'odom') -> PoseArray:
    """Return a geometry_msgs/PoseArray of (x, y) points (identity orientation)."""
    msg = PoseArray()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    for x, y in np.asarray(points, dtype=float).reshape(-1, 2).tolist():
        msg.poses.append(Pose(position=Point(x=x, y=y, z=0.0),
                              orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
    return msg


def points_from_pose_array(msg: PoseArray) -> np.ndarray:
    """Return the (N, 2) positions of a geometry_msgs/PoseArray."""
    return np.array([[p.position.x, p.position.y] for p in msg.poses],
                    dtype=float).reshape(-1, 2)


def goal_from_pose_stamped(msg: PoseStamped) -> np.ndarray:
    """Return the (x, y) goal of a geometry_msgs/PoseStamped."""
    return np.array([msg.pose.position.x, msg.pose.position.y], dtype=float)


def pose_stamped_message(xy, stamp_s: float, frame_id: str = 'odom') -> PoseStamped:
    """Return a geometry_msgs/PoseStamped at (x, y) with identity orientation."""
    msg = PoseStamped()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    msg.pose.position = Point(x=float(xy[0]), y=float(xy[1]), z=0.0)
    msg.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    return msg


def field_grid_message(potential: np.ndarray, resolution: float, origin_xy, stamp_s: float,
                       frame_id: str = 'odom') -> OccupancyGrid:
    """
    Return a potential as a nav_msgs/OccupancyGrid: V in [0, 1] scaled to 0..100, NaN as -1.

    Row-major from the origin cell (row = y), the layout of grid.Grid and of OccupancyGrid.
    """
    potential = np.asarray(potential, dtype=float)
    msg = OccupancyGrid()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = frame_id
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = potential.shape
    msg.info.origin.position = Point(x=float(origin_xy[0]), y=float(origin_xy[1]), z=0.0)
    msg.info.origin.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    scaled = np.full(potential.shape, -1, dtype=np.int8)
    known = np.isfinite(potential)
    scaled[known] = np.rint(np.clip(potential[known], 0.0, 1.0) * 100).astype(np.int8)
    msg.data = array.array('b', scaled.ravel().tobytes())
    return msg


def potential_from_field_grid(msg: OccupancyGrid) -> np.ndarray:
    """Return the (rows, cols) potential in [0, 1] of a field grid (NaN where unknown)."""
    data = np.asarray(msg.data, dtype=float).reshape(msg.info.height, msg.info.width)
    return np.where(data < 0, np.nan, data / 100.0)


def status_message(status: PlannerStatus) -> DiagnosticArray:
    """Return the planner's status as a DiagnosticArray with one DiagnosticStatus."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp_from_seconds(status.stamp_s)
    entry = DiagnosticStatus(level=bytes([status.state.level]), name=STATUS_NAME,
                             message=status.message or status.state.value,
                             hardware_id='ehpf_ros')
    entry.values = [KeyValue(key=k, value=v) for k, v in (
        ('state', status.state.value), ('attempt', str(status.attempt)),
        ('attempts', str(status.attempts)),
        ('distance_to_goal_m', repr(float(status.distance_to_goal_m))),
        ('local_fields', str(status.local_fields)),
        ('path_length_m', repr(float(status.path_length_m))),
        ('route_kind', status.route_kind), ('bets', str(status.bets)),
        ('bets_abandoned', str(status.bets_abandoned)),
        ('routes_refused', str(status.routes_refused)),
        ('best_length_m', repr(float(status.best_length_m))),
        ('abandoned_at', _text_of_points(status.abandoned_at)),
        ('waited_at', _text_of_points(status.waited_at)),
        ('replanned_at', _text_of_points(status.replanned_at)))]
    msg.status = [entry]
    return msg


def _text_of_points(points) -> str:
    """Return (x, y) points as a status value ``x,y;x,y`` (no points: empty text)."""
    return ';'.join(f'{x!r},{y!r}' for x, y in points)


def _points_text(text: str) -> tuple[tuple[float, float], ...]:
    """Return the (x, y) points of a status value ``x,y;x,y`` (empty text: none)."""
    return tuple((float(x), float(y)) for x, y in
                 (pair.split(',') for pair in text.split(';') if pair))


def status_from_message(msg: DiagnosticArray) -> PlannerStatus | None:
    """Return the planner status carried by a DiagnosticArray, or None if it carries none."""
    for entry in msg.status:
        if entry.name != STATUS_NAME:
            continue
        values = {kv.key: kv.value for kv in entry.values}
        try:
            return PlannerStatus(
                state=PlannerState(values['state']), attempt=int(values['attempt']),
                stamp_s=seconds_from_stamp(msg.header.stamp), message=entry.message,
                distance_to_goal_m=float(values.get('distance_to_goal_m', 'nan')),
                local_fields=int(values.get('local_fields', 0)),
                path_length_m=float(values.get('path_length_m', 0.0)),
                attempts=int(values.get('attempts', 1)),
                route_kind=values.get('route_kind', ''), bets=int(values.get('bets', 0)),
                bets_abandoned=int(values.get('bets_abandoned', 0)),
                routes_refused=int(values.get('routes_refused', 0)),
                best_length_m=float(values.get('best_length_m', 'inf')),
                abandoned_at=_points_text(values.get('abandoned_at', '')),
                waited_at=_points_text(values.get('waited_at', '')),
                replanned_at=_points_text(values.get('replanned_at', '')))
        except (KeyError, ValueError):
            return None
    return None


# --- experiment recorder --------------------------------------------------------------------

def count_from_message(msg: UInt32) -> int:
    """Return the count carried by a UInt32."""
    return int(msg.data)


def flag_from_message(msg: Bool) -> bool:
    """Return the setting carried by a Bool."""
    return bool(msg.data)


def field_grid_geometry(msg: OccupancyGrid) -> tuple[float, tuple[float, float]]:
    """Return the resolution [m/cell] and the (x, y) origin [m] of cell (0, 0) of a grid."""
    return float(msg.info.resolution), (float(msg.info.origin.position.x),
                                        float(msg.info.origin.position.y))


def declared_beam_count(msg: LaserScan) -> int | None:
    """
    Return how many beams a LaserScan declares by angle_min, angle_max and angle_increment.

    None where the declaration gives no usable count: a non-finite angle or increment, an
    increment finer than :data:`MIN_ANGLE_INCREMENT_RAD` (zero included), angle_max on the wrong
    side of angle_min, or more than :data:`MAX_DECLARED_BEAMS` beams.
    """
    limits = (msg.angle_min, msg.angle_max, msg.angle_increment)
    if (not all(math.isfinite(v) for v in limits)
            or abs(msg.angle_increment) < MIN_ANGLE_INCREMENT_RAD):
        return None
    with np.errstate(over='ignore'):
        steps = (np.float64(msg.angle_max) - msg.angle_min) / msg.angle_increment
    if not (math.isfinite(steps) and -0.5 <= steps < MAX_DECLARED_BEAMS - 0.5):
        return None
    return int(round(steps)) + 1


def scan_angles(msg: LaserScan) -> np.ndarray:
    """
    Return the beam angles [rad] that a LaserScan declares by angle_min, angle_max, increment.

    They do not follow the number of ranges, so that a scan whose ranges disagree with its
    angles can be told apart and refused (empty where :func:`declared_beam_count` gives no
    count).
    """
    count = declared_beam_count(msg)
    if count is None:
        return np.zeros(0)
    return msg.angle_min + msg.angle_increment * np.arange(count)
