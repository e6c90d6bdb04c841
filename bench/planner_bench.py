"""
Benchmark of the planner core: where the time from a scan to its segment goes.

Run as ``python bench/planner_bench.py``. It drives attempt 1 on two_walls several times with the
navigator the planner node runs (:mod:`ehpf_ros.evaluation.offline`: physics, lidar, 10 Hz
scans), and prints the median and 95th percentile of each stage over the scans that planned:
local problem, projection (the goal test, the line of sight and the GAs), field solve and
descent, and the navigator's whole step (the stages leave out the map update and the looks
whose plans were not taken). It does so for the paper's
GA and for the exhaustive choice among the beams' frontier positions, beside the target (median
step <= 10 ms from scan to segment). Then it drives attempt 1 with the GAs and with the exhaustive
choice on two_walls, house and 18 suite worlds (:func:`ga_versus_exhaustive`): what the GAs,
which search between the beams, gain in length and clearance and cost in milliseconds. The
node's own overhead (messages, controller) is not in the stage figures. The last line is
machine-readable. ``--node`` times the planner node instead,
from a scan's arrival to its cmd_vel (:func:`node_main`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.evaluation.offline import drive_attempt, world_physics  # noqa: E402
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path  # noqa: E402
from ehpf_ros.evaluation.worldgen import backslide_suite  # noqa: E402
from ehpf_ros.planning.local_planner import PlannerConfig  # noqa: E402
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig, WALL_MARGIN_M  # noqa: E402
from ehpf_ros.planning.projection import GAConfig  # noqa: E402
from ehpf_ros.planning.robot_model import RobotModel  # noqa: E402
from ehpf_ros.planning.status import PlannerState  # noqa: E402
from ehpf_ros.world.model import load_world  # noqa: E402

WORLD = 'two_walls'
REPEATS = 3  # drives of the whole attempt
TARGET_MEDIAN_MS = 10.0  # the target: median from a scan to its cmd_vel
MAX_ATTEMPT_S = 400.0  # [s] simulated, as the evaluation bench
GA_SUITE_WORLDS = 18  # three of each family of the backslide suite
GA_SUITE_SEED = 1  # not the evaluation bench's seed
STAGES = ('local_problem_ms', 'projection_ms', 'field_ms', 'descent_ms', 'total_ms')
# The navigator's whole step [ms], wall clock: the stages and what they leave out (the map
# update, the looks whose plans were not taken, such as the narrow one). The target's measure.
STEP = 'step_ms'


def stage_times(world, config: PlannerConfig) -> tuple[Navigator, dict[str, np.ndarray]]:
    """
    Drive attempt 1 ``REPEATS`` times; return the last navigator and the planning scans' times.

    Each stage's times [ms] are those of the scans that solved a local field, as the navigator
    the planner node runs measured them (its local problem includes reading the scan), and
    :data:`STEP` the whole step's.
    """
    times = {stage: [] for stage in STAGES + (STEP,)}
    for _ in range(REPEATS):
        physics, lidar = world_physics(world)
        navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1, planner=config))
        attempt = drive_attempt(navigator, physics, lidar, MAX_ATTEMPT_S)
        for step, step_ms in zip(attempt.steps, attempt.step_ms):
            if step.plans:
                for stage in STAGES:
                    times[stage].append(getattr(step.times, stage))
                times[STEP].append(step_ms)
    return navigator, {stage: np.array(values) for stage, values in times.items()}


def main() -> int:
    """Print the stage table for the GA and the exhaustive projection; return 0."""
    world = load_world(WORLD)
    shortest = shortest_path(world).length_m
    ga = PlannerConfig(wall_margin_m=WALL_MARGIN_M)
    exhaustive = replace(ga, ga=replace(ga.ga, exhaustive=True))
    stage_times(world, ga)  # warm-up: imports, factorisation caches
    columns = STAGES + (STEP,)
    print(f'{"projection":>11} {"stat":>6} ' + ' '.join(f'{s[:-3]:>14}' for s in columns))
    summary = {}
    for name, config in (('ga', ga), ('exhaustive', exhaustive)):
        navigator, times = stage_times(world, config)
        for stat, fn in (('median', np.median), ('p95', lambda t: np.percentile(t, 95))):
            print(f'{name:>11} {stat:>6} ' + ' '.join(f'{fn(times[s]):>14.2f}' for s in columns))
        summary[name] = float(np.median(times[STEP]))
        if name == 'ga':
            length, fields = navigator.path.length_m, navigator.local_fields
            print(f'planner_bench: {WORLD}, attempt 1 {length:.2f} m (x{length / shortest:.3f} '
                  f'the shortest {shortest:.2f} m), {fields} local fields, '
                  f'{navigator.explorer.fields_before_goal_in_view} before the goal came into '
                  f'view; {len(times["total_ms"])} planning scans over {REPEATS} drives')
    print(f'{"target":>11} {"median":>6} ' + ' '.join(f'{"":>14}' for _ in STAGES)
          + f' {TARGET_MEDIAN_MS:>14.2f}')
    print(f'planner_bench: ga_median_ms={summary["ga"]:.2f} '
          f'exhaustive_median_ms={summary["exhaustive"]:.2f} '
          f'target_median_ms={TARGET_MEDIAN_MS:.1f} '
          f'ratio={length / shortest:.3f} fields={fields}')
    means = ga_versus_exhaustive()
    print(f'planner_bench: ga_mean_ratio={means["ga"]:.3f} '
          f'exhaustive_mean_ratio={means["exhaustive"]:.3f}')
    return 0


def drive_first_attempt(world, ga: GAConfig):
    """
    Drive attempt 1 as the planner node does (its navigator, the physics world, 10 Hz scans).

    Returns (reached, length [m], least clearance [m], median ms of the scans that planned).
    """
    physics, lidar = world_physics(world)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(
        attempts=1, planner=PlannerConfig(wall_margin_m=WALL_MARGIN_M, ga=ga)))
    attempt = drive_attempt(navigator, physics, lidar, MAX_ATTEMPT_S)
    reached = attempt.ended and any(s.state is PlannerState.GOAL_REACHED
                                    for s in attempt.steps[-1].statuses)
    planning_ms = attempt.planning_ms
    return (reached, navigator.path.length_m, min_clearance(world, navigator.path.points),
            float(np.median(planning_ms)) if planning_ms else 0.0)


def ga_versus_exhaustive() -> dict[str, float]:
    """
    Print attempt 1 with the q_p GAs against the exhaustive choice among the beams; return means.

    On two_walls, house and :data:`GA_SUITE_WORLDS` worlds of ``backslide_suite(.., seed 1)``
    (every family, every sensor), each driven by the navigator the node runs. The GAs search
    between the beams (eq. 5 over a quadrant's arcs, eq. 6 along the chosen arc); exhaustive
    takes the best beam. Per world: length over the shortest path, least clearance, median
    time of the scans that planned.
    """
    worlds = [load_world('two_walls'), load_world('house'),
              *backslide_suite(GA_SUITE_WORLDS, GA_SUITE_SEED)]
    variants = (('ga', GAConfig()), ('exhaustive', GAConfig(exhaustive=True)))
    print(f'\nga versus exhaustive: attempt 1, {len(worlds)} worlds (two_walls, house, '
          f'backslide_suite({GA_SUITE_WORLDS}, seed {GA_SUITE_SEED}))')
    print(f'{"world":<26}' + ''.join(f'{name + " " + col:>22}' for name, _ in variants
                                     for col in ('ratio', 'clear [m]', 'plan ms')))
    rows = {name: [] for name, _ in variants}
    for world in worlds:
        shortest = shortest_path(world).length_m
        line = f'{world.name:<26}'
        for name, ga in variants:
            reached, length, clearance, ms = drive_first_attempt(world, ga)
            ratio = length / shortest if reached else math.inf
            rows[name].append((ratio, clearance, ms))
            line += f'{ratio:>22.3f}{clearance:>22.3f}{ms:>22.1f}'
        print(line, flush=True)
    means = {}
    for name, _ in variants:
        values = np.array(rows[name])
        done = np.isfinite(values[:, 0])
        means[name] = float(values[done, 0].mean())
        print(f'{name:<12} reached {int(done.sum())}/{len(values)}, mean ratio '
              f'{values[done, 0].mean():.3f}, mean least clearance {values[:, 1].mean():.3f} m, '
              f'median plan {np.median(values[:, 2]):.1f} ms')
    both = np.isfinite(np.array(rows['ga'])[:, 0]) & np.isfinite(
        np.array(rows['exhaustive'])[:, 0])
    diff = np.array(rows['ga'])[both, 0] - np.array(rows['exhaustive'])[both, 0]
    print(f'ga - exhaustive ratio where both reached ({int(both.sum())} worlds): mean '
          f'{diff.mean():+.3f}, ga shorter in {int((diff < -1e-3).sum())}, longer in '
          f'{int((diff > 1e-3).sum())}')
    return means


def node_main() -> int:
    """
    Print the planner node's time from a scan's arrival to its cmd_vel, by stage; return 0.

    Runs ``python bench/planner_bench.py --node``: the simulator (lockstep) and the planner
    node on one private context and executor for the first attempt on two_walls; the node
    times every scan it answers (wall clock), and the navigator splits that into local problem
    (the scan's own reading on every scan; the full local problem only on the scans that plan
    or may see the goal, see :class:`ehpf_ros.planning.navigator.ScanView`), projection (GA and the
    known geometry), field and descent (on the scans that plan).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ehpf_ros.nodes.planner import Planner
    from ehpf_ros.nodes.simulator import Simulator
    from ehpf_ros.planning.status import PlannerState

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
          f'{planner.navigator.path.length_m:.2f} m, {planner.navigator.local_fields} local '
          f'fields, {len(timings)} scans ({int(planned.sum())} planned on)')
    # The rest: what the stages leave out (the map update, the node's conversions, the looks
    # whose plans were not taken, such as the narrow one and the known way on from q_p).
    rest = latency - np.array([t[1].total_ms for t in timings])
    print(f'{"scans":>8} {"stat":>6} {"scan->cmd_vel":>14} '
          + ' '.join(f'{s[:-3]:>14}' for s in stages) + f' {"rest":>14}')
    for name, rows in (('all', np.ones(len(timings), bool)), ('planned', planned),
                       ('tracking', ~planned)):
        for stat, fn in (('median', np.median), ('p95', lambda t: np.percentile(t, 95))):
            split = [fn([getattr(t[1], s) for t, keep in zip(timings, rows) if keep])
                     for s in stages]
            print(f'{name:>8} {stat:>6} {fn(latency[rows]):>14.2f} '
                  + ' '.join(f'{v:>14.2f}' for v in split) + f' {fn(rest[rows]):>14.2f}')
    print(f'planner_bench --node: median_ms={np.median(latency):.2f} '
          f'p95_ms={np.percentile(latency, 95):.2f} '
          f'planned_median_ms={np.median(latency[planned]):.2f} '
          f'target_median_ms={TARGET_MEDIAN_MS:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(node_main() if '--node' in sys.argv[1:] else main())
