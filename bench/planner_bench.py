"""
Benchmark of the planner core: where the time from a scan to its segment goes.

Run as ``python bench/planner_bench.py``. It drives the offline first attempt on two_walls once
(:func:`ehpf_ros.local_planner.simulate_first_attempt`), then replays every scan of it through
:func:`ehpf_ros.local_planner.plan_step` several times with the same pose, ranges and visited
points, and prints the median and 95th percentile of each stage: local problem, projection (the
goal test, the line of sight and the GAs), field solve and descent. It does so for the paper's
GA and for the exhaustive table minimum that gives the same answers, beside the issue's target
(median <= 10 ms from scan to segment). The node's own overhead (messages, controller) is not
in these figures. The last line is machine-readable. ``--node`` times the planner node instead,
from a scan's arrival to its cmd_vel (:func:`node_main`).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.local_planner import (plan_step, PlannerConfig, remember_hits,  # noqa: E402
                                    scan_at, simulate_first_attempt)
from ehpf_ros.physics import WallGeometry  # noqa: E402
from ehpf_ros.shortest_path import shortest_path  # noqa: E402
from ehpf_ros.world import load_world  # noqa: E402

WORLD = 'two_walls'
REPEATS = 5  # replays of the whole attempt
TARGET_MEDIAN_MS = 10.0  # the target: median from a scan to its cmd_vel
STAGES = ('local_problem_ms', 'projection_ms', 'field_ms', 'descent_ms', 'total_ms')


def replay_inputs(world, config: PlannerConfig):
    """
    Return the attempt and, per scan, (pose, angles, ranges, visited, known hits).

    As the attempt planned them: the known hits are the returns of its earlier scans.
    """
    attempt = simulate_first_attempt(world, config)
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    visited = [np.array(world.start[:2], float)]
    known = np.zeros((0, 2))
    inputs = []
    for plan in attempt.plans:
        pose = plan.problem.pose
        angles, ranges = scan_at(world, walls, pose)
        inputs.append((pose, angles, ranges, np.array(visited), known))
        known = remember_hits(known, plan.problem.hits)
        if len(plan.segment):
            visited.append(plan.segment[-1])
    return attempt, inputs


def stage_times(world, config: PlannerConfig, inputs) -> dict[str, np.ndarray]:
    """Return every stage's times [ms] over ``REPEATS`` replays of the scans."""
    times = {stage: [] for stage in STAGES}
    for _ in range(REPEATS):
        for pose, angles, ranges, visited, known in inputs:
            plan = plan_step(pose, angles, ranges, world.sensor, world.robot_radius_m,
                             world.goal, visited, config, known_hits=known,
                             bounds=world.bounds)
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


def node_main() -> int:
    """
    Print the planner node's time from a scan's arrival to its cmd_vel, by stage; return 0.

    Runs ``python bench/planner_bench.py --node``: the simulator (lockstep) and the planner
    node on one private context and executor for the first attempt on two_walls; the node
    times every scan it answers (wall clock), and the navigator splits that into local problem
    (the scan's own reading on every scan; the full local problem only on the scans that plan
    or may see the goal, see :class:`ehpf_ros.navigator.ScanView`), projection (GA and the
    known geometry), field and descent (on the scans that plan).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ehpf_ros.nodes.planner import Planner
    from ehpf_ros.nodes.simulator import Simulator
    from ehpf_ros.status import PlannerState

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    namespace = '/planner_bench'
    planner = Planner(context=context, namespace=namespace, parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('attempts', value=1)])
    simulator = Simulator(context=context, namespace=namespace, parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('real_time_factor', value=1000.0),
        Parameter('lockstep_timeout_s', value=30.0)])
    try:
        for node in (planner, simulator):
            executor.add_node(node)
        while (planner.navigator.state is not PlannerState.FINISHED
               and simulator.physics.time_s < 300.0):
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        planner.destroy_node()
        simulator.destroy_node()
        rclpy.try_shutdown(context=context)
    timings = planner.scan_timings
    latency = np.array([t[0] for t in timings])
    planned = np.array([t[2] for t in timings])
    stages = ('local_problem_ms', 'projection_ms', 'field_ms', 'descent_ms')
    print(f'planner_bench --node: {WORLD} attempt 1 through the nodes, '
          f'{planner.navigator.path_length_m:.2f} m, {planner.navigator.local_fields} local '
          f'fields, {len(timings)} scans ({int(planned.sum())} planned on)')
    print(f'{"scans":>8} {"stat":>6} {"scan->cmd_vel":>14} '
          + ' '.join(f'{s[:-3]:>14}' for s in stages))
    for name, rows in (('all', np.ones(len(timings), bool)), ('planned', planned),
                       ('tracking', ~planned)):
        for stat, fn in (('median', np.median), ('p95', lambda t: np.percentile(t, 95))):
            split = [fn([getattr(t[1], s) for t, keep in zip(timings, rows) if keep])
                     for s in stages]
            print(f'{name:>8} {stat:>6} {fn(latency[rows]):>14.2f} '
                  + ' '.join(f'{v:>14.2f}' for v in split))
    print(f'planner_bench --node: median_ms={np.median(latency):.2f} '
          f'p95_ms={np.percentile(latency, 95):.2f} '
          f'planned_median_ms={np.median(latency[planned]):.2f} '
          f'target_median_ms={TARGET_MEDIAN_MS:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(node_main() if '--node' in sys.argv[1:] else main())
