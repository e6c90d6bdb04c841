"""
The last check on every command: never drive into what the scan shows, moving or not.

Whatever the planner decided, a return of the current scan may stand where it did not plan: a
disc crossing, a door that shut, a wall seen late round a corner. Before a command goes out,
the robot's disk is swept along the arc the command drives (speeds held, as they are until the
next scan) for as far as the robot needs to stop from that speed: the distance covered until
the next command, plus the braking distance. Where the swept disk would come closer than
:data:`STOP_MARGIN_M` to a return, both speeds are scaled down together (the same arc, only
slower) to what can still stop short of it; once stopped, the robot may still turn on the
spot, as a disk turns within its own footprint. It is the approach model of Nav2's collision
monitor, on the scan's returns themselves.

The planner keeps the robot further from the walls it plans round than this margin, so the
check acts only where something stands that the plan did not expect. A body in motion
(:mod:`ehpf_ros.learning.moving_returns`) may come on while the robot stops, so its returns
are kept :data:`MOVING_MARGIN_M` further off (:func:`keeping_off`): the robot waits for it
to pass, or backs away, rather than drive up to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

STOP_MARGIN_M = 0.02  # [m] the swept disk keeps this from every return
# [m] once nearer than STOP_MARGIN_M (driven there by the plan, or something came close), the
# disk may still creep on as long as it keeps this much: a robot beside a wall is not frozen.
FLOOR_M = 0.01
# [m] nearer than the floor, an arc must end at least this much further off than it starts: a
# tangent arc keeps the distance only as the model drives it, and the robot drives it a few
# millimetres off (drive lag, the turn rate it reaches).
FLOOR_GAIN_M = 0.003
BRAKE_MPS2 = 1.0  # [m/s^2] deceleration counted on (the simulator's drive brakes at 2)
REACTION_S = 0.1  # [s] a command is held until the next one: the scan period
ARC_STEP_M = 0.01  # [m] spacing of the robot's positions checked along the arc
# [m] kept from a return of a body in motion beyond STOP_MARGIN_M: what a disc at 0.5 m/s
# covers while the robot reacts and brakes from its top speed (0.5 m/s: 0.1 s + 0.125 s), and
# as much again for its bearing to change.
MOVING_MARGIN_M = 0.15


@dataclass(frozen=True)
class Guarded:
    """A command after the check, and what held it back."""

    linear_mps: float
    angular_radps: float
    fraction: float  # of the forward speed kept: 1 when nothing held it back, 0 to stop

    @property
    def held(self) -> bool:
        """Whether something in the way slowed or stopped the command."""
        return self.fraction < 1.0


def stopping_distance(speed_mps: float) -> float:
    """Return the distance [m] driven from ``speed_mps`` until the robot stands."""
    speed = abs(speed_mps)
    return speed * REACTION_S + speed * speed / (2.0 * BRAKE_MPS2)


def speed_to_stop_within(distance_m: float) -> float:
    """Return the largest speed [m/s] whose :func:`stopping_distance` is ``distance_m``."""
    distance = max(0.0, distance_m)
    return BRAKE_MPS2 * (-REACTION_S + math.sqrt(REACTION_S ** 2 + 2.0 * distance / BRAKE_MPS2))


def arc_points(pose, linear_mps: float, angular_radps: float, length_m: float) -> np.ndarray:
    """Return the positions (N, 2) [m] along the arc ``(v, w)`` drives from ``pose``, every cm."""
    x, y, yaw = (float(v) for v in pose)
    s = np.linspace(0.0, length_m, max(2, int(math.ceil(length_m / ARC_STEP_M)) + 1))
    s = s * math.copysign(1.0, linear_mps)
    curvature = angular_radps / linear_mps if linear_mps else 0.0
    if abs(curvature) < 1e-9:
        return np.column_stack([x + s * math.cos(yaw), y + s * math.sin(yaw)])
    heading = yaw + curvature * s
    return np.column_stack([x + (np.sin(heading) - math.sin(yaw)) / curvature,
                            y - (np.cos(heading) - math.cos(yaw)) / curvature])


def guard(pose, linear_mps: float, angular_radps: float,
          distance_to_returns: Callable[[np.ndarray], np.ndarray], radius_m: float) -> Guarded:
    """
    Return the command ``(v, w)`` slowed where the scan's returns stand in its way.

    ``distance_to_returns`` maps positions (N, 2) [m] to their distance [m] to the nearest
    return of the scan (inf without one). The arc is checked as far as
    :func:`stopping_distance` of ``v``; its first position closer than ``radius_m`` +
    :data:`STOP_MARGIN_M` to a return bounds the distance the robot may still need, and both
    speeds are scaled to :func:`speed_to_stop_within` it. Stopped, the robot may still turn on
    the spot. A robot already that close is held to :data:`FLOOR_M` instead, or, nearer still,
    may only drive an arc none of whose points comes nearer and that ends
    :data:`FLOOR_GAIN_M` further off.
    """
    if linear_mps == 0.0:
        return Guarded(linear_mps, angular_radps, 1.0)
    reach = stopping_distance(linear_mps)
    points = arc_points(pose, linear_mps, angular_radps, reach)
    distance = distance_to_returns(points)
    limit = radius_m + STOP_MARGIN_M
    if distance[0] < limit:
        limit = radius_m + FLOOR_M
    if distance[0] < limit:  # nearer than the floor: on only away, no point of it nearer
        if np.min(distance[1:]) >= distance[0] and distance[-1] >= distance[0] + FLOOR_GAIN_M:
            return Guarded(linear_mps, angular_radps, 1.0)
        return Guarded(0.0, angular_radps, 0.0)
    inside = np.flatnonzero(distance < limit)
    if not len(inside):
        return Guarded(linear_mps, angular_radps, 1.0)
    free_m = reach * (inside[0] - 1) / (len(points) - 1)
    fraction = min(1.0, speed_to_stop_within(free_m) / abs(linear_mps))
    if fraction == 0.0:
        return Guarded(0.0, angular_radps, 0.0)
    return Guarded(linear_mps * fraction, angular_radps * fraction, fraction)


def keeping_off(distance_to_returns: Callable[[np.ndarray], np.ndarray],
                moving_points: np.ndarray,
                margin_m: float = MOVING_MARGIN_M) -> Callable[[np.ndarray], np.ndarray]:
    """
    Return ``distance_to_returns`` with the returns of moving bodies (K, 2) [m] nearer by margin.

    What :func:`guard` is given then keeps the robot ``margin_m`` further from them than from
    what stands.
    """
    moving_points = np.asarray(moving_points, dtype=float).reshape(-1, 2)
    if not len(moving_points):
        return distance_to_returns
    tree = cKDTree(moving_points)

    def distance(points: np.ndarray) -> np.ndarray:
        return np.minimum(distance_to_returns(points), tree.query(points)[0] - margin_m)
    return distance


def back_up_command(pose, hits: np.ndarray, speed_mps: float) -> tuple[float, float]:
    """
    Return the straight command ``(v, 0)`` that moves the robot away from its nearest return.

    Backwards when the nearest return lies ahead of the robot, forwards when behind; a command
    to check with :func:`guard` like any other. No return: stand still.
    """
    hits = np.asarray(hits, dtype=float).reshape(-1, 2)
    if not len(hits):
        return 0.0, 0.0
    x, y, yaw = (float(v) for v in pose)
    nearest = hits[np.argmin(np.hypot(hits[:, 0] - x, hits[:, 1] - y))]
    ahead = (nearest[0] - x) * math.cos(yaw) + (nearest[1] - y) * math.sin(yaw)
    return (-speed_mps if ahead >= 0.0 else speed_mps), 0.0
