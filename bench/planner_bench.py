"""
Benchmark of the planner core (issue 5): where the time from a scan to its segment goes.

Run as ``python bench/planner_bench.py``. It drives the offline first attempt on two_walls once
(:func:`ehpf_ros.local_planner.simulate_first_attempt`), then replays every scan of it through
:func:`ehpf_ros.local_planner.plan_step` several times with the same pose, ranges and visited
points, and prints the median and 95th percentile of each stage: local problem, projection (the
goal test, the line of sight and the GAs), field solve and descent. It does so for the paper's
GA and for the exhaustive table minimum that gives the same answers, beside the issue's target
(median <= 10 ms from scan to segment). The node's own overhead (messages, controller) is not
in these figures. The last line is machine-readable.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.local_planner import (plan_step, PlannerConfig, scan_at,  # noqa: E402
                                    simulate_first_attempt)
from ehpf_ros.physics import WallGeometry  # noqa: E402
from ehpf_ros.shortest_path import shortest_path  # noqa: E402
from ehpf_ros.world import load_world  # noqa: E402

WORLD = 'two_walls'
REPEATS = 5  # replays of the whole attempt
TARGET_MEDIAN_MS = 10.0  # issue 5: median from a scan to its cmd_vel
STAGES = ('local_problem_ms', 'projection_ms', 'field_ms', 'descent_ms', 'total_ms')


def replay_inputs(world, config: PlannerConfig):
    """Return the attempt and, per scan, (pose, angles, ranges, visited) as it planned them."""
    attempt = simulate_first_attempt(world, config)
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    visited = [np.array(world.start[:2], float)]
    inputs = []
    for plan in attempt.plans:
        pose = plan.problem.pose
        angles, ranges = scan_at(world, walls, pose)
        inputs.append((pose, angles, ranges, np.array(visited)))
        if len(plan.segment):
            visited.append(plan.segment[-1])
    return attempt, inputs


def stage_times(world, config: PlannerConfig, inputs) -> dict[str, np.ndarray]:
    """Return every stage's times [ms] over ``REPEATS`` replays of the scans."""
    times = {stage: [] for stage in STAGES}
    for _ in range(REPEATS):
        for pose, angles, ranges, visited in inputs:
            plan = plan_step(pose, angles, ranges, world.sensor, world.robot_radius_m,
                             world.goal, visited, config)
            for stage in STAGES:
                times[stage].append(getattr(plan.times, stage))
    return {stage: np.array(values) for stage, values in times.items()}


def main() -> int:
    """Print the stage table for the GA and the exhaustive projection; return 0."""
    world = load_world(WORLD)
    shortest = shortest_path(world).length_m
    ga = PlannerConfig()
    exhaustive = replace(ga, ga=replace(ga.ga, exhaustive=True))
    attempt, inputs = replay_inputs(world, ga)
    stage_times(world, ga, inputs[:2])  # warm-up: imports, factorisation caches
    print(f'planner_bench: {WORLD}, first attempt {attempt.length_m:.2f} m '
          f'(x{attempt.length_m / shortest:.3f} the shortest {shortest:.2f} m), '
          f'{attempt.fields} local fields, {attempt.fields_before_goal_in_view} before the goal '
          f'came into view; {len(inputs)} scans x {REPEATS} replays')
    print(f'{"projection":>11} {"stat":>6} ' + ' '.join(f'{s[:-3]:>14}' for s in STAGES))
    summary = {}
    for name, config in (('ga', ga), ('exhaustive', exhaustive)):
        times = stage_times(world, config, inputs)
        for stat, fn in (('median', np.median), ('p95', lambda t: np.percentile(t, 95))):
            print(f'{name:>11} {stat:>6} ' + ' '.join(f'{fn(times[s]):>14.2f}' for s in STAGES))
        summary[name] = float(np.median(times['total_ms']))
    print(f'{"target":>11} {"median":>6} {"":>14} {"":>14} {"":>14} {"":>14} '
          f'{TARGET_MEDIAN_MS:>14.2f}')
    print(f'planner_bench: ga_median_ms={summary["ga"]:.2f} '
          f'exhaustive_median_ms={summary["exhaustive"]:.2f} '
          f'target_median_ms={TARGET_MEDIAN_MS:.1f} '
          f'ratio={attempt.length_m / shortest:.3f} fields={attempt.fields}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
