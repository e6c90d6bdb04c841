"""
What the experiment's recorder heard, and how it becomes the attempts of ``results.json``.

ROS-free: the recorder node (nodes/recorder.py) only converts messages and appends them to a
:class:`Recording`; everything here works on those plain arrays, so that it is unit tested
without rclpy. Attempts are told apart by stamps alone (simulated seconds): attempt k holds
what is stamped after the end of attempt k - 1 and up to its own end (the stamp of the status
that closes it). Simulated time does not advance between attempts (lockstep holds it while
the planner resets the simulator and waits for the evolved route), and the simulator resets the
robot, not the clock, so stamps grow over the whole run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np
import shapely

from ehpf_ros.evaluation.shortest_path import min_clearance, NoPathError, shortest_path
from ehpf_ros.field.global_field import plan_global
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.world.model import path_length, World

DECIMALS = 4  # coordinates in results.json are rounded to 0.1 mm; the measures use those
LINE_OF_SIGHT_TOLERANCE_M = 0.1  # [m] a q_p this near the robot-goal ray was not the GA's
QP_MATCH_M = 0.15  # [m] the streamline end and its projected point are at most this apart
# [m] the sensed outlines are thinned to this (Douglas-Peucker): beam ends on a wall or on the
# range circle are nearly collinear, and a few hundred full scans make a slow figure.
OUTLINE_TOLERANCE_M = 0.01


class EndReason:
    """Why an attempt ended, as the text of the exit message."""

    GOAL = 'reached the goal'
    UNREACHABLE = 'the planner found the goal unreachable'
    SIM_TIMEOUT = 'exceeded the simulated-time bound'
    WALL_TIMEOUT = 'exceeded the wall-time bound'


@dataclass(frozen=True)
class Scan:
    """One scan as the recorder keeps it: stamp [s], beam angles [rad] relative to heading."""

    stamp_s: float
    angles: np.ndarray  # (B,) [rad]
    ranges: np.ndarray  # (B,) [m], inf = no return, NaN = invalid (REP 117)
    range_max_m: float


@dataclass(frozen=True)
class LocalField:
    """One local field: the potential (NaN where not part of the problem) and its grid."""

    stamp_s: float
    potential: np.ndarray  # (rows, cols) in [0, 1], rows grow with y
    resolution: float  # [m / cell]
    origin: tuple[float, float]  # lower-left corner of cell (0, 0) [m]


@dataclass
class Recording:
    """Everything the recorder keeps, in arrival order per topic."""

    odom: list = field(default_factory=list)  # (stamp [s], x [m], y [m], yaw [rad])
    collisions: list = field(default_factory=list)  # contact counts, one per scan instant
    struck: list = field(default_factory=list)  # in a changing world, as collisions
    statuses: list = field(default_factory=list)  # (PlannerStatus, wall arrival [s])
    projected_points: list = field(default_factory=list)  # (stamp [s], (N, 2) points)
    local_paths: list = field(default_factory=list)  # (stamp [s], (N, 2) points)
    evolved_paths: list = field(default_factory=list)  # (stamp [s], (N, 2) points)
    scans: list = field(default_factory=list)  # Scan, attempt 1 only
    local_fields: list = field(default_factory=list)  # LocalField, attempt 1 only


@dataclass(frozen=True)
class AttemptEnd:
    """The status that closed an attempt, and when the recorder heard it (wall clock)."""

    attempt: int
    stamp_s: float
    state: PlannerState
    local_fields: int
    message: str
    wall_s: float  # [s] monotonic wall time of arrival


def attempt_ends(statuses: list) -> list[AttemptEnd]:
    """
    Return the end of every closed attempt, in order, from (PlannerStatus, wall [s]) pairs.

    The first status that ends an attempt counts (a repeat of the same end is ignored), so
    the k-th entry is attempt k's end.
    """
    ends = []
    for status, wall_s in statuses:
        if status.state.ends_attempt and status.attempt == len(ends) + 1:
            ends.append(AttemptEnd(status.attempt, status.stamp_s, status.state,
                                   status.local_fields, status.message, wall_s))
    return ends


def attempt_of_stamps(stamps: np.ndarray, end_stamps: list[float]) -> np.ndarray:
    """
    Return the 1-based attempt of each stamp given the end stamps of the closed attempts.

    A stamp equal to an end belongs to the attempt it ends; anything after the last end
    belongs to the attempt that runs then.
    """
    return np.searchsorted(np.asarray(end_stamps, float), np.asarray(stamps, float),
                           side='left') + 1


def in_attempt(stamp_s: float, attempt: int, end_stamps: list[float]) -> bool:
    """Tell whether a stamp belongs to an attempt (see :func:`attempt_of_stamps`)."""
    return int(attempt_of_stamps(np.array([stamp_s]), end_stamps)[0]) == attempt


def attempt_path(odom: list, attempt: int, end_stamps: list[float]) -> np.ndarray:
    """
    Return the driven (x, y) of an attempt from odometry, in stamp order, repeats dropped.

    Coordinates are rounded to :data:`DECIMALS`, the precision results.json keeps, so that
    the measures computed from it equal those recomputed from the file.
    """
    if not odom:
        return np.zeros((0, 2))
    records = np.array(odom, dtype=float).reshape(-1, 4)
    records = records[np.argsort(records[:, 0], kind='stable')]
    points = np.round(records[attempt_of_stamps(records[:, 0], end_stamps) == attempt, 1:3],
                      DECIMALS)
    if len(points) < 2:
        return points
    moved = np.any(np.diff(points, axis=0) != 0.0, axis=1)
    return points[np.concatenate([[True], moved])]


def attempt_collisions(odom: list, collisions: list, attempt: int,
                       end_stamps: list[float]) -> int:
    """
    Return the simulator's contact count at the end of an attempt.

    The simulator publishes odom and then the count at every scan instant (with odom at the
    scan rate they pair one to one) and restarts the count at each reset, so attempt k's value
    is the count paired with its last odom. Should a message have been lost (the lists differ
    in length), the largest count heard is returned: an upper bound, never a hidden contact.
    """
    if not collisions:
        return 0
    if len(collisions) != len(odom):
        return int(max(collisions))
    stamps = np.array([o[0] for o in odom], dtype=float)
    mine = np.flatnonzero(attempt_of_stamps(stamps, end_stamps) == attempt)
    return int(collisions[mine[-1]]) if len(mine) else 0


def last_in_attempt(stamped: list, attempt: int, end_stamps: list[float]):
    """Return the value of the last (stamp, value) of an attempt, None if there is none."""
    mine = [(s, v) for s, v in stamped if in_attempt(s, attempt, end_stamps)]
    return max(mine, key=lambda item: item[0])[1] if mine else None


def distinct_segments(local_paths: list, attempt: int, end_stamps: list[float]) -> list:
    """Return an attempt's local segments in stamp order, each once (repeats dropped)."""
    segments = []
    for stamp, points in sorted(local_paths, key=lambda item: item[0]):
        if not in_attempt(stamp, attempt, end_stamps) or len(points) < 2:
            continue
        repeated = segments and segments[-1].shape == points.shape
        if repeated and np.allclose(segments[-1], points):
            continue
        segments.append(points)
    return segments


def route_followed(evolved_paths: list, attempt: int, end_stamps: list[float]):
    """
    Return the evolved route attempt k (k >= 2) followed: the last one stamped for its start.

    The optimiser stamps a route with the end of the attempt it learnt from, so attempt k's
    route carries the end stamp of attempt k - 1; None for attempt 1 or when none came.
    """
    if attempt < 2 or len(end_stamps) < attempt - 1:
        return None
    start = end_stamps[attempt - 2]
    candidates = [(s, p) for s, p in evolved_paths if s >= start - 1e-9
                  and (attempt > len(end_stamps) or s < end_stamps[attempt - 1])]
    return max(candidates, key=lambda item: item[0])[1] if candidates else None


def beam_ends(pose, scan: Scan) -> np.ndarray:
    """
    Return the (B, 2) world points where each beam of a scan ends.

    inf (no return) and readings beyond the range end at the range; NaN and negative
    (invalid) beams are dropped.
    """
    x, y, yaw = (float(v) for v in pose)
    valid = np.isfinite(scan.ranges) | np.isposinf(scan.ranges)
    valid &= ~(scan.ranges < 0.0)
    reach = np.minimum(scan.ranges[valid], scan.range_max_m)
    angles = scan.angles[valid] + yaw
    return np.column_stack([x + reach * np.cos(angles), y + reach * np.sin(angles)])


def beam_hits(pose, scan: Scan) -> np.ndarray:
    """Return the (H, 2) world points of the beams that hit something within range."""
    hits = np.isfinite(scan.ranges) & (scan.ranges >= 0.0) & (scan.ranges < scan.range_max_m)
    return beam_ends(pose, Scan(scan.stamp_s, scan.angles[hits], scan.ranges[hits],
                                scan.range_max_m))


def sensed_region(pose, scan: Scan, full_circle: bool) -> np.ndarray:
    """
    Return the polygon a scan sensed: its beam end points, through the robot if not a circle.

    A sensor that does not see all round sweeps a sector, whose outline runs from the robot
    out along the first beam, over the beam ends and back.
    """
    ends = beam_ends(pose, scan)
    if full_circle:
        return ends
    return np.vstack([np.asarray(pose, float)[:2], ends])


def simplified_outlines(polygons: list, tolerance_m: float = OUTLINE_TOLERANCE_M) -> list:
    """
    Return each (N, 2) polygon thinned so that its outline moves by at most ``tolerance_m``.

    Polygons of fewer than three points are dropped (a scan with no valid beam).
    """
    kept = [np.asarray(p, float) for p in polygons if len(p) >= 3]
    if not kept:
        return []
    rings = shapely.simplify(np.array([shapely.linearrings(p) for p in kept]), tolerance_m,
                             preserve_topology=False)
    outlines = [shapely.get_coordinates(ring)[:-1] for ring in rings]
    return [o for o in outlines if len(o) >= 3]


def poses_by_stamp(odom: list) -> dict:
    """Return a stamp [s] -> (x, y, yaw) array dict of the odometry (the last one per stamp)."""
    return {o[0]: np.array(o[1:4], dtype=float) for o in odom}


def chosen_by_search(robot, projected_point, goal,
                     tolerance_m: float = LINE_OF_SIGHT_TOLERANCE_M) -> bool:
    """
    Tell whether a projected point was chosen by the frontier search, not by line of sight.

    The goal itself and a point on the ray from the robot towards the goal are the planner's
    direct choices; anything off that ray came from the genetic search over the frontier.
    """
    robot, qp, goal = (np.asarray(v, float)[:2] for v in (robot, projected_point, goal))
    if np.linalg.norm(qp - goal) <= tolerance_m:
        return False
    ray = goal - robot
    length = np.linalg.norm(ray)
    if length == 0.0:
        return False
    along = float(np.dot(qp - robot, ray) / length)
    off = abs(float(ray[0] * (qp - robot)[1] - ray[1] * (qp - robot)[0]) / length)
    return not (along > 0.0 and off <= tolerance_m)


def _json_points(points) -> list:
    """Return (N, 2) points as a JSON list of [x, y], rounded to :data:`DECIMALS`."""
    array = np.round(np.asarray(points, float).reshape(-1, 2), DECIMALS)
    return array.tolist()


def local_field_example(recording: Recording, world: World,
                        first_end_s: float | None) -> dict | None:
    """
    Return attempt 1's example field for the report, None if it solved none.

    The first field whose projected point came from the frontier search, else the first
    field; its streamline is the local path published for the same scan, its q_p the
    attempt's projected point nearest to the streamline's end.
    """
    ends = [first_end_s] if first_end_s is not None else []
    fields = sorted((f for f in recording.local_fields if in_attempt(f.stamp_s, 1, ends)),
                    key=lambda f: f.stamp_s)
    if not fields:
        return None
    paths = {s: p for s, p in recording.local_paths if len(p) >= 2}
    poses = poses_by_stamp(recording.odom)
    qps = last_in_attempt(recording.projected_points, 1, ends)
    qps = np.zeros((0, 2)) if qps is None else qps
    candidates = []
    for local in fields:
        streamline = paths.get(local.stamp_s)
        if streamline is None:
            later = [s for s in paths if s >= local.stamp_s]
            streamline = paths[min(later)] if later else None
        pose = poses.get(local.stamp_s)
        robot = pose[:2] if pose is not None else (
            streamline[0] if streamline is not None else None)
        qp = None
        if streamline is not None:
            qp = streamline[-1]
            if len(qps):
                nearest = qps[np.argmin(np.linalg.norm(qps - streamline[-1], axis=1))]
                if np.linalg.norm(nearest - streamline[-1]) <= QP_MATCH_M:
                    qp = nearest
        searched = (qp is not None and robot is not None
                    and chosen_by_search(robot, qp, world.goal))
        candidates.append((searched, local, streamline, robot, qp, pose))
    searched = [c for c in candidates if c[0]]
    _, local, streamline, robot, qp, pose = searched[0] if searched else candidates[0]
    example = {'origin': [float(local.origin[0]), float(local.origin[1])],
               'resolution': float(local.resolution),
               'potential': [[None if not math.isfinite(v) else round(float(v), 3)
                              for v in row] for row in local.potential],
               'stamp_s': local.stamp_s, 'chosen_by_search': bool(searched)}
    if streamline is not None:
        example['streamline'] = _json_points(streamline)
    if robot is not None:
        example['robot'] = _json_points(robot)[0]
    if qp is not None:
        example['projected_point'] = _json_points(qp)[0]
    scans = [s for s in recording.scans if s.stamp_s == local.stamp_s]
    if scans and pose is not None:
        example['obstacles'] = _json_points(beam_hits(pose, scans[-1]))
    return example


@dataclass(frozen=True)
class AttemptOutcome:
    """How an attempt ended, for the results and the exit message."""

    attempt: int
    reached_goal: bool
    reason: str  # one of EndReason
    detail: str = ''  # the planner's message, or the bound that was hit


def attempt_records(recording: Recording, world: World, outcomes: list[AttemptOutcome],
                    end_stamps: list[float], start_wall_s: float,
                    stop_wall_s: float) -> list[dict]:
    """
    Return the ``attempts`` list of results.json, one record per attempt that ran.

    ``end_stamps`` holds the end of every attempt in ``outcomes`` (for one cut short by a
    bound, the last stamp heard); ``start_wall_s`` and ``stop_wall_s`` are the monotonic wall
    times [s] the run started and the recorder stopped (the end of an attempt cut short).
    """
    ends = attempt_ends(recording.statuses)
    poses = poses_by_stamp(recording.odom)
    records = []
    for outcome in outcomes:
        k = outcome.attempt
        path = attempt_path(recording.odom, k, end_stamps)
        begin_s = end_stamps[k - 2] if k >= 2 else 0.0
        statuses_k = [s for s, _ in recording.statuses if s.attempt == k]
        local_fields = (ends[k - 1].local_fields if k <= len(ends)
                        else max((s.local_fields for s in statuses_k), default=0))
        wall_end = ends[k - 1].wall_s if k <= len(ends) else stop_wall_s
        wall_begin = ends[k - 2].wall_s if k >= 2 else start_wall_s
        projected = last_in_attempt(recording.projected_points, k, end_stamps)
        record = {
            'attempt': k, 'reached_goal': outcome.reached_goal,
            'collisions': attempt_collisions(recording.odom, recording.collisions, k,
                                             end_stamps),
            'path_length_m': path_length(path) if len(path) else 0.0,
            'min_clearance_m': min_clearance(world.layout(k), path) if len(path) else 0.0,
            'local_fields': int(local_fields),
            'projected_points': _json_points(projected if projected is not None
                                             else np.zeros((0, 2))),
            'path': path.tolist(),
            'sim_time_s': round(end_stamps[k - 1] - begin_s, 6),
            'wall_time_s': round(wall_end - wall_begin, 3),
            'end': outcome.reason if not outcome.detail
            else f'{outcome.reason} ({outcome.detail})'}
        if recording.struck:
            record['struck'] = attempt_collisions(recording.odom, recording.struck, k,
                                                  end_stamps)
        segments = distinct_segments(recording.local_paths, k, end_stamps)
        if segments:
            record['segments'] = [_json_points(s) for s in segments]
        route = route_followed(recording.evolved_paths, k, end_stamps)
        if route is not None and len(route):
            record['route'] = _json_points(route)
        if statuses_k:
            record.update(route_figures(statuses_k[-1]))
        if k == 1:
            regions = [sensed_region(poses[s.stamp_s], s, world.sensor.full_circle)
                       for s in recording.scans
                       if s.stamp_s in poses and in_attempt(s.stamp_s, 1, end_stamps)]
            record['sensed_regions'] = [_json_points(o) for o in simplified_outlines(regions)]
        records.append(record)
    return records


def route_figures(status: PlannerStatus) -> dict:
    """Return what an attempt's last status says of its routes, for results.json."""
    return {'route_kind': status.route_kind or 'explored', 'bets': status.bets,
            'bets_abandoned': status.bets_abandoned, 'routes_refused': status.routes_refused,
            'best_length_m': (status.best_length_m if math.isfinite(status.best_length_m)
                              else None),
            'bets_abandoned_at': _json_points(np.array(status.abandoned_at).reshape(-1, 2)),
            'waited_at': _json_points(np.array(status.waited_at).reshape(-1, 2)),
            'replanned_at': _json_points(np.array(status.replanned_at).reshape(-1, 2))}


def failure_message(outcomes: list[AttemptOutcome], attempts: int) -> str:
    """Return the exit message: empty when every planned attempt reached the goal."""
    lines = [f'attempt {o.attempt} of {attempts} did not reach the goal: {o.reason}'
             + (f' ({o.detail})' if o.detail else '')
             for o in outcomes if not o.reached_goal]
    if len(outcomes) < attempts:
        lines.append(f'attempts {len(outcomes) + 1}..{attempts} did not run')
    return '\n'.join(lines)


def reference_results(world: World) -> dict:
    """
    Return the top-level results of the references: shortest path and global field path.

    Both are measured with the same :func:`path_length` and :func:`min_clearance` as the
    attempts; a reference that does not exist has null numbers (and an empty path).
    """
    try:
        shortest = shortest_path(world)
        top = {'shortest_path_m': shortest.length_m,
               'shortest_path': _json_points(shortest.path)}
    except NoPathError:
        top = {'shortest_path_m': None, 'shortest_path': []}
    top['straight_line_m'] = float(np.linalg.norm(np.subtract(world.start[:2], world.goal)))
    started = time.perf_counter()
    try:
        plan = plan_global(world)
    except ValueError:
        top['global_hpf'] = {'path_length_m': None, 'min_clearance_m': None,
                             'solve_ms': (time.perf_counter() - started) * 1e3, 'path': []}
    else:
        path = np.round(plan.path, DECIMALS)
        top['global_hpf'] = {'path_length_m': path_length(path),
                             'min_clearance_m': min_clearance(world, path),
                             'solve_ms': plan.solve_ms, 'path': path.tolist()}
    return top


def assemble_results(recording: Recording, world: World, outcomes: list[AttemptOutcome],
                     end_stamps: list[float], seed: int, mode: str, start_wall_s: float,
                     stop_wall_s: float) -> dict:
    """Return the whole results dict (the schema of report.py) of a recorded run."""
    results = {'world': world.name, 'seed': int(seed), 'mode': mode}
    if world.changes.attempt_walls:
        # Walls come and go between attempts: the references are those of the last attempt's
        # layout, what the attempts learn towards (doors open, no discs).
        last = max((outcome.attempt for outcome in outcomes), default=1)
        results['reference_attempt'] = last
        results.update(reference_results(world.layout(last)))
    else:
        results.update(reference_results(world.layout(1)))
    results['attempts'] = attempt_records(recording, world, outcomes, end_stamps,
                                          start_wall_s, stop_wall_s)
    example = local_field_example(recording, world, end_stamps[0] if end_stamps else None)
    if example is not None:
        results['local_field_example'] = example
    return results
