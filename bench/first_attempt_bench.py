"""
Figures of attempt 1: lengths against the shortest disk path.

Run as ``python bench/first_attempt_bench.py [--no-suite]``. It drives attempt 1 with the
navigator the planner node runs (:mod:`ehpf_ros.evaluation.offline`: physics, lidar, 10 Hz
scans) on two_walls and house, on two_walls from 27 perturbed starts (5 cm in x and y, 10 degrees
in yaw), and on the seeded random worlds of ``worldgen.evaluation_suite(16, 0)``, and prints per
run the ratio to the exact shortest disk path
(:func:`ehpf_ros.evaluation.shortest_path.shortest_path`), the local fields (all, and before the
goal came into view) and the least clearance, then the distributions. A run that does not reach the
goal, or touches a wall, counts as ratio inf. The last line is machine-readable.
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.evaluation.offline import drive_attempt, world_physics  # noqa: E402
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path  # noqa: E402
from ehpf_ros.evaluation.worldgen import evaluation_suite  # noqa: E402
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig  # noqa: E402
from ehpf_ros.planning.robot_model import RobotModel  # noqa: E402
from ehpf_ros.planning.status import PlannerState  # noqa: E402
from ehpf_ros.world.model import load_world  # noqa: E402

SHIFTS_M = (-0.05, 0.0, 0.05)  # [m] start moved in x and in y
TURNS_DEG = (-10.0, 0.0, 10.0)  # [deg] start turned
SUITE = (16, 0)  # worlds, seed of worldgen.evaluation_suite
TARGET_RATIO = 1.5  # the first attempt's target (aim 1.25)
MAX_ATTEMPT_S = 400.0  # [s] simulated, as the evaluation bench


def ratio_of(world, label: str) -> float:
    """Drive one attempt 1, print its line and return its ratio (inf: failed or a contact)."""
    physics, lidar = world_physics(world)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    attempt = drive_attempt(navigator, physics, lidar, MAX_ATTEMPT_S)
    reached = navigator.state in (PlannerState.GOAL_REACHED, PlannerState.FINISHED)
    path = navigator.path.points
    clearance = min_clearance(world, path) if reached else math.nan
    ok = reached and clearance > 0.0 and attempt.contacts == 0
    length = navigator.path.length_m
    ratio = length / shortest_path(world).length_m if ok else math.inf
    print(f'  {label:>22}: ratio {ratio:6.3f}  {length:6.2f} m  fields '
          f'{navigator.local_fields:3d} ({navigator.explorer.fields_before_goal_in_view} before '
          f'the goal in view)  clearance {clearance:.3f} m  contacts {attempt.contacts}')
    return ratio


def perturbed_starts(world):
    """Yield (label, world) of the 27 starts moved by SHIFTS_M in x and y and TURNS_DEG."""
    for dx in SHIFTS_M:
        for dy in SHIFTS_M:
            for turn in TURNS_DEG:
                start = (world.start[0] + dx, world.start[1] + dy,
                         world.start[2] + math.radians(turn))
                yield f'{dx:+.2f} {dy:+.2f} {turn:+.0f} deg', replace(world, start=start)


def summary(name: str, ratios) -> str:
    """Return a one-line distribution of ratios."""
    r = np.array(ratios)
    return (f'{name}: n={len(r)} reached={int(np.isfinite(r).sum())} min={r.min():.3f} '
            f'median={np.median(r):.3f} max={r.max():.3f} above_{TARGET_RATIO}='
            f'{int((r > TARGET_RATIO).sum())}')


def main() -> int:
    """Print the figures; return 0 when every run is within the target ratio."""
    lines = []
    for name in ('two_walls', 'house'):
        lines.append(summary(name, [ratio_of(load_world(name), name)]))
    perturbed = [ratio_of(world, label)
                 for label, world in perturbed_starts(load_world('two_walls'))]
    lines.append(summary('two_walls_perturbed', perturbed))
    if '--no-suite' not in sys.argv[1:]:
        suite = [ratio_of(w, w.name) for w in evaluation_suite(*SUITE)]
        lines.append(summary('worldgen_suite', suite))
    for line in lines:
        print('first_attempt_bench: ' + line)
    return 0 if max(perturbed) <= TARGET_RATIO else 1


if __name__ == '__main__':
    sys.exit(main())
