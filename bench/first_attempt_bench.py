"""
Figures of attempt 1: lengths against the shortest disk path.

Run as ``python bench/first_attempt_bench.py [--no-suite]``, or ``... --headings [SEED]``
(:func:`headings_main`). It drives attempt 1 with the
navigator the planner node runs (:mod:`ehpf_ros.evaluation.offline`: physics, lidar, 10 Hz
scans) on two_walls and house, on two_walls from 27 perturbed starts (5 cm in x and y, 10 degrees
in yaw), and on the seeded random worlds of ``worldgen.evaluation_suite(16, 0)``, and prints per
run the ratio to the exact shortest disk path
(:func:`ehpf_ros.evaluation.shortest_path.shortest_path`), the local fields (all, and before the
goal came into view) and the least clearance, then the distributions. A run that does not reach the
goal, or touches a wall, counts as ratio inf. The last line is machine-readable.
"""

from __future__ import annotations

from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
import math
from pathlib import Path
import random
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.evaluation.offline import drive_attempt, world_physics  # noqa: E402
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path  # noqa: E402
from ehpf_ros.evaluation.worldgen import backslide_suite, evaluation_suite, kind_of  # noqa: E402
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig  # noqa: E402
from ehpf_ros.planning.robot_model import RobotModel  # noqa: E402
from ehpf_ros.planning.status import PlannerState  # noqa: E402
from ehpf_ros.world.model import load_world  # noqa: E402

SHIFTS_M = (-0.05, 0.0, 0.05)  # [m] start moved in x and in y
TURNS_DEG = (-10.0, 0.0, 10.0)  # [deg] start turned
SUITE = (16, 0)  # worlds, seed of worldgen.evaluation_suite
TARGET_RATIO = 1.5  # the first attempt's target (aim 1.25)
MAX_ATTEMPT_S = 400.0  # [s] simulated, as the evaluation bench
HEADINGS_WORLDS = 60  # of backslide_suite, as the evaluation bench
HEADINGS_JOBS = 2  # processes


def ratio_of(world, label: str | None) -> float:
    """
    Drive one attempt 1, print its line and return its ratio (inf: failed or a contact).

    ``label`` None prints nothing.
    """
    physics, lidar = world_physics(world)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    attempt = drive_attempt(navigator, physics, lidar, MAX_ATTEMPT_S)
    reached = navigator.state in (PlannerState.GOAL_REACHED, PlannerState.FINISHED)
    path = navigator.path.points
    clearance = min_clearance(world, path) if reached else math.nan
    ok = reached and clearance > 0.0 and attempt.contacts == 0
    length = navigator.path.length_m
    ratio = length / shortest_path(world).length_m if ok else math.inf
    if label is None:
        return ratio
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


def turned_to_a_random_heading(world, seed: int, index: int):
    """Return the world with its start turned to a heading drawn for (seed, index)."""
    yaw = random.Random(1000 * seed + index).uniform(-math.pi, math.pi)
    return replace(world, start=(world.start[0], world.start[1], yaw))


def _heading_ratios(args) -> tuple[float, float]:
    """Return a suite world's ratio from its own start heading and from a random one."""
    world, seed, index = args
    return (ratio_of(world, None),
            ratio_of(turned_to_a_random_heading(world, seed, index), None))


def headings_main(seed: int) -> int:
    """
    Print attempt 1 from the suite's start headings and from random ones, by family; return 0.

    The worlds of ``backslide_suite(60, seed)`` (the evaluation bench's with seed 0), whose
    starts face the goal within 20 or 60 degrees, each driven again from its start turned to a
    heading drawn uniformly (seeded per world): what a robot set down facing anywhere meets,
    a narrow sensor above all. Mean ratio to the shortest disk path per family, both in the
    same run.
    """
    worlds = backslide_suite(HEADINGS_WORLDS, seed)
    with ProcessPoolExecutor(HEADINGS_JOBS) as pool:
        pairs = list(pool.map(_heading_ratios,
                              [(world, seed, k) for k, world in enumerate(worlds)]))
    families = defaultdict(list)
    for world, pair in zip(worlds, pairs):
        families[kind_of(world.name)].append(pair)
    print(f'{"family":>10} {"worlds":>6} {"own heading":>12} {"random":>8}')
    for family, rows in list(families.items()) + [('all', pairs)]:
        own, turned = np.array(rows).T
        print(f'{family:>10} {len(rows):>6} {np.mean(own):>12.4f} {np.mean(turned):>8.4f}')
    own, turned = np.array(pairs).T
    print(f'first_attempt_bench --headings: seed={seed} worlds={len(pairs)} '
          f'own_mean={np.mean(own):.4f} random_mean={np.mean(turned):.4f} '
          f'failed={int((~np.isfinite(own)).sum() + (~np.isfinite(turned)).sum())}')
    return 0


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
    if '--headings' in sys.argv[1:]:
        after = sys.argv[sys.argv.index('--headings') + 1:]
        sys.exit(headings_main(int(after[0]) if after else 0))
    sys.exit(main())
