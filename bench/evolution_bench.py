"""
Route evolution on two_walls: route lengths against the shortest disk path, and run times.

Attempt 1 is a synthetic path that wanders towards a dead end and then goes round the long
way; the map is what a 1.5 m, 360 beam lidar sees along it (the analytic ray caster of
ehpf_ros.sim.physics). Attempts 2 and 3 are emulated: the robot follows the evolved route exactly,
scanning every ``SCAN_STEP_M``, and when a newly seen wall makes the rest of the route unsafe it
evolves a new route from where it stands (as the planner replans). Run:

    .venv/bin/python bench/evolution_bench.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.learning.evolution import Attempt, evolve_route, path_length
from ehpf_ros.learning.routes import EvolutionSettings, Mode, resample, route_is_safe
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import load_world

SCAN_STEP_M = 0.25  # [m] travelled between scans of the emulated drive
REPLAN_GENERATIONS = 15  # generations of a replan mid-attempt (the planner's budget is small)
TARGET_RATIO = 1.08  # the target: attempt 3 at most this times the shortest path (aim 1.03)

# Attempt 1 on two_walls: towards the gap above wall 1, back (a dead end it feared), then round
# the lower end of wall 1 and the lower end of wall 2.
LONG_WAY = np.array([[8.75, 7.9], [7.6, 8.3], [6.4, 8.6], [7.4, 8.2], [8.5, 7.2],
                     [8.7, 5.6], [8.6, 4.4], [6.5, 2.8], [3.4, 0.4], [2.4, 0.4],
                     [1.01, 1.35]])
# Another attempt 1: round the lower end of wall 1, then between the walls and round the upper
# end of wall 2 (a homotopy 1.7 m longer than the shortest, whose other sides were not seen).
BETWEEN = np.array([[8.75, 7.9], [8.45, 4.45], [1.2, 3.95], [0.42, 3.5], [0.45, 3.0],
                    [1.01, 1.35]])


class Scanner:
    """The world's lidar, ray-cast analytically, feeding a sensed map."""

    def __init__(self, world):
        self.world = world
        self.walls = WallGeometry.of(world.segments(include_bounds=True),
                                     world.wall_thickness_m / 2)
        self.angles = beam_angles(world.sensor)

    def scan_into(self, sensed: SensedMap, pose_xy, yaw: float = 0.0):
        """Scan from pose_xy and add it to the map."""
        angles = yaw + self.angles
        ranges = cast_rays(np.asarray(pose_xy, float), angles, self.walls,
                           self.world.sensor.range_m)
        sensed.add_scan(pose_xy, angles, ranges, self.world.sensor.range_m)

    def along(self, sensed: SensedMap, path: np.ndarray):
        """Scan every SCAN_STEP_M along a path."""
        for point in resample(path, SCAN_STEP_M):
            self.scan_into(sensed, point)


def steps_along(route: np.ndarray, step_m: float) -> np.ndarray:
    """Return points along a route at most step_m apart, every vertex included."""
    pieces = [route[:1]]
    for a, b in zip(route[:-1], route[1:]):
        count = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        pieces.append(a + (b - a) * (np.arange(1, count + 1) / count)[:, None])
    return np.vstack(pieces)


def drive(route: np.ndarray, sensed: SensedMap, scanner: Scanner, world, mode: Mode,
          seed: int, settings: EvolutionSettings):
    """Follow a route, scanning; replan from the current point when it becomes unsafe."""
    goal = np.asarray(world.goal, float)
    replan_settings = EvolutionSettings(**{**settings.__dict__,
                                           'generations': REPLAN_GENERATIONS})
    driven, replans = [route[0]], 0
    ahead = steps_along(route, SCAN_STEP_M)[1:]
    while len(ahead):
        point, ahead = ahead[0], ahead[1:]
        driven.append(point)
        scanner.scan_into(sensed, point)
        rest = np.vstack([point, ahead]) if len(ahead) else None
        if rest is not None and not route_is_safe(rest, sensed, world.robot_radius_m, mode):
            replans += 1
            plan = evolve_route([], sensed, point, goal, world.robot_radius_m, mode,
                                seed + replans, replan_settings).via_points
            ahead = steps_along(plan, SCAN_STEP_M)[1:]
    return np.array(driven), replans


def run(first: np.ndarray, mode: Mode, seed: int, settings: EvolutionSettings, world,
        reference: float):
    """Run attempt 1 (synthetic) and two emulated attempts; print a line per attempt."""
    scanner = Scanner(world)
    sensed = SensedMap.for_world(world)
    scanner.along(sensed, first)
    attempts = [Attempt(first.copy(), resample(first, 0.05))]
    print(f'{mode.value:12s} attempt 1: driven {path_length(first):6.2f} m '
          f'({path_length(first) / reference:.3f} x shortest)')
    for number in (2, 3):
        began = time.perf_counter()
        route = evolve_route(attempts, sensed, world.start[:2], world.goal,
                             world.robot_radius_m, mode, seed + number, settings)
        elapsed = time.perf_counter() - began
        driven, replans = drive(route.via_points, sensed, scanner, world, mode, seed, settings)
        attempts.append(Attempt(route.via_points, driven))
        print(f'{mode.value:12s} attempt {number}: evolved {route.length_m:6.2f} m '
              f'({route.length_m / reference:.3f} x), {len(route.via_points):2d} via points, '
              f'unknown {route.crosses_unknown_m:5.2f} m, in {elapsed * 1e3:6.0f} ms; '
              f'driven {path_length(driven):6.2f} m '
              f'({path_length(driven) / reference:.3f} x, target <= {TARGET_RATIO}), '
              f'{replans} replans, clearance {min_clearance(world, driven):.3f} m')


def main():
    """Print the figures for both modes."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--generations', type=int, default=EvolutionSettings().generations)
    args = parser.parse_args()
    world = load_world('two_walls')
    reference = shortest_path(world).length_m
    print(f'two_walls: shortest collision-free disk path {reference:.3f} m '
          f'(straight line {np.linalg.norm(np.subtract(world.goal, world.start[:2])):.3f} m)')
    settings = EvolutionSettings(generations=args.generations)
    for name, first in (('long way with a dead end', LONG_WAY), ('between the walls', BETWEEN)):
        print(f'attempt 1 {name}:')
        for mode in (Mode.EXPLORE, Mode.CONSERVATIVE):
            run(first, mode, args.seed, settings, world, reference)


if __name__ == '__main__':
    main()
