"""
Attempt 1 on robots unlike the suite's: sparse rings, long and short ranges, narrow views.

The evaluation suites draw their robots from a narrow band (sensors of 180 to 360 degrees with a
beam per degree, 1.5 to 3 m, radii 0.15 to 0.3 m). A user's robot may be none of these. For
each robot of :data:`ROBOTS` and each family of the backslide suite (crossing walls, post
fields, rooms, U traps, zig-zags, far doors) it draws a world of its own for that robot
(:func:`ehpf_ros.evaluation.worldgen.random_world`, seed ``--seed`` * 1000 + 10 * family +
robot) and drives attempt 1 of the navigator as the nodes drive it: the physics world at 10 ms
steps, a lidar scan every 10 steps, at most 400 simulated seconds. The *ratio* is the length
driven over the exact shortest path for the disk.

It prints one line per run as it ends, then a table per robot (success, mean and worst ratio
over the runs that reached the goal, contacts, local fields) and a machine-readable last line
``robots_bench: runs=.. success=.. mean=.. worst=.. contacts=..``::

    .venv/bin/python bench/robots_bench.py [--seed 7] [--robots ring24,long8,...] [--jobs 2]
"""

from __future__ import annotations

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import math
import sys
import time

from ehpf_ros.evaluation.offline import drive_attempt, world_physics
from ehpf_ros.evaluation.shortest_path import shortest_path
from ehpf_ros.evaluation.worldgen import BACKSLIDE_FAMILIES, random_world
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import path_length

MAX_ATTEMPT_S = 400.0  # [s] simulated, as the evaluation bench
# name: (world-file sensor, robot radius [m])
ROBOTS = {
    'ring24': ({'range': 3.5, 'fov_deg': 360, 'beams': 24}, 0.2),  # a sonar-like ring, 15 deg
    'short72': ({'range': 1.2, 'fov_deg': 360, 'beams': 72}, 0.2),  # 1.2 m, 5 degrees apart
    'long8': ({'range': 8.0, 'fov_deg': 270, 'beams': 1081}, 0.2),  # reaches most walls
    'long12': ({'range': 12.0, 'fov_deg': 360, 'beams': 720}, 0.3),  # sees the whole world
    'dense1440': ({'range': 6.0, 'fov_deg': 360, 'beams': 1440}, 0.25),
    'big45': ({'range': 4.0, 'fov_deg': 360, 'beams': 360}, 0.45),
    'tiny08': ({'range': 2.5, 'fov_deg': 360, 'beams': 360}, 0.08),
    'fov60': ({'range': 4.0, 'fov_deg': 60, 'beams': 121}, 0.18),  # a depth camera's view
    'fov90': ({'range': 2.0, 'fov_deg': 90, 'beams': 91}, 0.10),
    'fov120': ({'range': 2.5, 'fov_deg': 120, 'beams': 61}, 0.2),  # 2 degrees apart
    'fov200': ({'range': 3.0, 'fov_deg': 200, 'beams': 201}, 0.2),
}


def run(robot: str, family: str, seed: int) -> dict:
    """Return the row of one robot in one family's world."""
    sensor, radius = ROBOTS[robot]
    row = {'robot': robot, 'family': family, 'message': ''}
    started = time.monotonic()
    try:
        world = random_world(seed * 1000 + 10 * BACKSLIDE_FAMILIES.index(family)
                             + list(ROBOTS).index(robot), family, sensor, radius,
                             f'{family}_{robot}')
        physics, lidar = world_physics(world)
        navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
        poses = []
        drive_attempt(navigator, physics, lidar, MAX_ATTEMPT_S,
                      lambda pose, ranges, stamp_s: poses.append(pose[:2].copy()))
        reached = navigator.state in (PlannerState.GOAL_REACHED, PlannerState.FINISHED)
        row.update(reached=reached, state=navigator.state.value, contacts=physics.contacts,
                   fields=navigator.local_fields,
                   ratio=path_length(poses) / shortest_path(world).length_m if reached
                   else math.nan)
    except Exception as error:  # one broken world must not end the bench
        row['message'] = f'{type(error).__name__}: {error}'
    row['wall_s'] = time.monotonic() - started
    return row


def line(row: dict) -> str:
    """Return the one-line account of a run."""
    name = f'{row["family"]}_{row["robot"]}'
    if row['message']:
        return f'{name:>20}: ERROR {row["message"]}'
    result = f'{row["ratio"]:.3f}x' if row['reached'] else row['state'].upper()
    return (f'{name:>20}: {result:>12} {row["fields"]:4d} fields {row["contacts"]} contacts '
            f'{row["wall_s"]:6.1f} s wall')


def figures(rows: list[dict]) -> dict:
    """Return runs, success, mean and worst ratio, contacts and fields of some rows."""
    ran = [r for r in rows if not r['message']]
    ratios = [r['ratio'] for r in ran if r['reached']]
    return {'runs': len(rows), 'success': sum(r['reached'] for r in ran),
            'mean': sum(ratios) / len(ratios) if ratios else math.nan,
            'worst': max(ratios) if ratios else math.nan,
            'contacts': sum(r['contacts'] for r in ran),
            'fields': sum(r['fields'] for r in ran), 'errors': len(rows) - len(ran)}


def parse_args(argv):
    """Return the command line's options."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--seed', type=int, default=7, help='seed of the worlds')
    parser.add_argument('--robots', default=','.join(ROBOTS),
                        help='comma-separated robots, of: ' + ', '.join(ROBOTS))
    parser.add_argument('--jobs', type=int, default=2, help='worker processes')
    args = parser.parse_args(argv)
    args.robots = tuple(r.strip() for r in args.robots.split(',') if r.strip())
    unknown = sorted(set(args.robots) - set(ROBOTS))
    if unknown:
        parser.error(f'unknown robots {unknown}: choose from {list(ROBOTS)}')
    if args.jobs < 1:
        parser.error('--jobs must be positive')
    return args


def main(argv=None) -> int:
    """Run every robot in every family; print the lines, the table, the summary."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    started = time.monotonic()
    runs = [(robot, family) for robot in args.robots for family in BACKSLIDE_FAMILIES]
    print(f'robots_bench: {len(args.robots)} robots x {len(BACKSLIDE_FAMILIES)} families, '
          f'seed {args.seed}, {args.jobs} jobs', flush=True)
    rows = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for future in as_completed([pool.submit(run, robot, family, args.seed)
                                    for robot, family in runs]):
            rows.append(future.result())
            print(line(rows[-1]), flush=True)
    print()
    print(f'{"robot":>10} {"sensor":>22} {"radius":>6} | {"success":>7} {"mean":>6} '
          f'{"worst":>6} {"contacts":>8} {"fields":>6} | worst world')
    for robot in args.robots:
        sensor, radius = ROBOTS[robot]
        mine = [r for r in rows if r['robot'] == robot]
        f = figures(mine)
        reached = [r for r in mine if not r['message'] and r['reached']]
        failed = [r['family'] for r in mine if r['message'] or not r['reached']]
        worst_world = (', '.join(f'{name} FAILED' for name in failed) if failed else
                       max(reached, key=lambda r: r['ratio'])['family'])
        described = f'{sensor["range"]:g} m {sensor["fov_deg"]:g} deg {sensor["beams"]}'
        print(f'{robot:>10} {described:>22} {radius:6.2f} | {f["success"]:3d}/{f["runs"]:<3d} '
              f'{f["mean"]:6.3f} {f["worst"]:6.3f} {f["contacts"]:8d} {f["fields"]:6d} | '
              f'{worst_world}')
    f = figures(rows)
    print(f'{"all":>10} {"":>22} {"":>6} | {f["success"]:3d}/{f["runs"]:<3d} {f["mean"]:6.3f} '
          f'{f["worst"]:6.3f} {f["contacts"]:8d} {f["fields"]:6d} |')
    print(f'robots_bench: runs={f["runs"]} success={f["success"]} mean={f["mean"]:.3f} '
          f'worst={f["worst"]:.3f} contacts={f["contacts"]} errors={f["errors"]} '
          f'wall_s={time.monotonic() - started:.0f}')
    return 1 if f['errors'] else 0


if __name__ == '__main__':
    sys.exit(main())
