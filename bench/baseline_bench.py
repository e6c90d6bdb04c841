"""
EHPF's first attempt beside the usual way: optimistic replanning on the attempt's own map.

For every world of the seeded backslide suite
(:func:`ehpf_ros.evaluation.worldgen.backslide_suite`: crossing walls, post fields, rooms, U traps,
zig-zag corridors, far doors; sensors of 180 to 360 degrees, radii 0.15 to 0.3 m) and for the
paper's two_walls and house (family ``paper``), it drives attempt 1 of the navigator
(:class:`ehpf_ros.planning.navigator.Navigator`, one attempt) and attempt 1 of the baseline
(:class:`ehpf_ros.evaluation.baseline.OptimisticReplanner`: shortest path on the map so far with
unknown cells taken as free, replanned as the scans show walls), each as the nodes drive it: the
physics world at 10 ms steps, a lidar scan every 10 steps (10 Hz), the command applied until the
next scan, at most 400 simulated seconds. A planner's *ratio* is the length it drove (along the
scan poses) over the exact shortest path for the disk
(:func:`ehpf_ros.evaluation.shortest_path.shortest_path`); it can fall a little below 1, as the
goal counts as reached 0.1 m before it. Contacts are the physics world's; each world's line also
gives the least clearance along the driven path (a planner that passes walls closer drives less).

It prints one line per world as it ends, then a table per family: runs, the success of each
planner, the mean and worst ratio of each over the runs it reached the goal in, and
EHPF / baseline, the mean over the worlds both reached of EHPF's length over the baseline's
(below 1: EHPF drove less), with how many of those EHPF drove less in; then the same over all
worlds, and a machine-readable last line ``baseline_bench: runs=.. ehpf_success=..
baseline_success=.. ehpf_mean=.. baseline_mean=.. ehpf_worst=.. baseline_worst=..
ehpf_over_baseline=.. ehpf_shorter=.. paired=.. ehpf_contacts=.. baseline_contacts=..
ehpf_least_clearance_m=.. baseline_least_clearance_m=..``; the least clearance is the
smallest gap [m] between the robot's edge and a wall along the driven path, in any world::

    .venv/bin/python bench/baseline_bench.py [--n 60] [--seed 0]
        [--families crossing,posts,rooms,trap,zigzag,far_door,paper] [--jobs 2]
"""

from __future__ import annotations

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import math
import sys
import time

from ehpf_ros.evaluation.baseline import OptimisticReplanner
from ehpf_ros.evaluation.offline import drive_attempt, world_physics  # noqa: E402
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.evaluation.worldgen import BACKSLIDE_FAMILIES, backslide_suite, kind_of
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import load_world, path_length

MAX_ATTEMPT_S = 400.0  # [s] simulated, as the evaluation bench
PAPER_WORLDS = ('two_walls', 'house')
PAPER = 'paper'  # the family of the paper's two worlds
FAMILIES = BACKSLIDE_FAMILIES + (PAPER,)
PLANNERS = ('ehpf', 'baseline')


def make_planner(kind: str, world):
    """Return a fresh first-attempt planner of ``kind`` for the world's robot."""
    robot = RobotModel.of(world)
    if kind == 'ehpf':
        return Navigator(robot, NavigatorConfig(attempts=1))
    return OptimisticReplanner(robot)


def drive(world, planner) -> dict:
    """Drive one attempt as the nodes do; return reached, length [m], contacts, times [s]."""
    started = time.monotonic()
    physics, lidar = world_physics(world)
    poses = []
    drive_attempt(planner, physics, lidar, MAX_ATTEMPT_S,
                  lambda pose, ranges, stamp_s: poses.append(pose[:2].copy()))
    return {'reached': planner.state in (PlannerState.GOAL_REACHED, PlannerState.FINISHED),
            'length_m': path_length(poses), 'contacts': physics.contacts,
            'clearance_m': min_clearance(world, poses),
            'sim_s': physics.time_s, 'wall_s': time.monotonic() - started,
            'state': planner.state.value}


def run_world(world) -> dict:
    """Return the row of one world: its shortest path and each planner's attempt 1."""
    row = {'world': world.name, 'family': family_of(world.name), 'message': ''}
    try:
        row['shortest_m'] = shortest_path(world).length_m
        for kind in PLANNERS:
            outcome = drive(world, make_planner(kind, world))
            outcome['ratio'] = (outcome['length_m'] / row['shortest_m'] if outcome['reached']
                                else math.nan)
            row[kind] = outcome
    except Exception as error:  # one broken world must not end a bench of sixty
        row['message'] = f'{type(error).__name__}: {error}'
    return row


def family_of(name: str) -> str:
    """Return the family of a world by its name."""
    return PAPER if name in PAPER_WORLDS else kind_of(name)


def mean(values) -> float:
    """Return the mean of the finite values, NaN when there are none."""
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def worst(values) -> float:
    """Return the largest of the finite values, NaN when there are none."""
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def world_line(row: dict) -> str:
    """Return the one-line account of a world."""
    if row['message']:
        return f'{row["world"]:>26}: ERROR {row["message"]}'
    parts = [f'{row["world"]:>26}: shortest {row["shortest_m"]:6.2f} m']
    for kind in PLANNERS:
        o = row[kind]
        result = f'{o["ratio"]:.3f}x' if o['reached'] else o['state'].upper()
        parts.append(f'{kind} {result:>11} {o["length_m"]:6.2f} m {o["contacts"]} contacts '
                     f'clear {o["clearance_m"]:.3f} m {o["sim_s"]:5.1f} s sim '
                     f'{o["wall_s"]:5.1f} s wall')
    return '  '.join(parts)


def figures(rows: list[dict]) -> dict:
    """Return the summary figures of some rows (those that ran), in the last line's order."""
    rows = [r for r in rows if not r['message']]
    ratios = {kind: [r[kind]['ratio'] for r in rows] for kind in PLANNERS}
    paired = [r['ehpf']['length_m'] / r['baseline']['length_m'] for r in rows
              if r['ehpf']['reached'] and r['baseline']['reached']]
    out = {'runs': len(rows)}
    for name, value in (('success', lambda k: sum(r[k]['reached'] for r in rows)),
                        ('mean', lambda k: mean(ratios[k])),
                        ('worst', lambda k: worst(ratios[k]))):
        out.update({f'{kind}_{name}': value(kind) for kind in PLANNERS})
    out.update(ehpf_over_baseline=mean(paired), ehpf_shorter=sum(p < 1.0 for p in paired),
               paired=len(paired))
    out.update({f'{kind}_contacts': sum(r[kind]['contacts'] for r in rows)
                for kind in PLANNERS})
    out.update({f'{kind}_least_clearance_m': min((r[kind]['clearance_m'] for r in rows),
                                                 default=math.nan) for kind in PLANNERS})
    return out


HEADER = (f'{"family":>10} {"runs":>4} | {"success":^13} | {"mean ratio":^13} | '
          f'{"worst ratio":^13} | {"EHPF/baseline":^20} | contacts')
SUBHEADER = (f'{"":>10} {"":>4} | {"EHPF":>6} {"base":>6} | {"EHPF":>6} {"base":>6} | '
             f'{"EHPF":>6} {"base":>6} | {"mean":>6} {"shorter":>13} | EHPF base')


def table_line(name: str, f: dict) -> str:
    """Return one row of the family table."""
    runs = max(f['runs'], 1)
    return (f'{name:>10} {f["runs"]:4d} | {f["ehpf_success"] / runs:6.0%} '
            f'{f["baseline_success"] / runs:6.0%} | {f["ehpf_mean"]:6.3f} '
            f'{f["baseline_mean"]:6.3f} | {f["ehpf_worst"]:6.3f} {f["baseline_worst"]:6.3f} | '
            f'{f["ehpf_over_baseline"]:6.3f} {f["ehpf_shorter"]:6d} of {f["paired"]:3d} | '
            f'{f["ehpf_contacts"]:4d} {f["baseline_contacts"]:4d}')


def worlds_of(n: int, seed: int, families: tuple[str, ...]) -> list:
    """Return the suite's worlds of the chosen families, the paper's two if chosen."""
    suite = [w for w in backslide_suite(n, seed) if kind_of(w.name) in families]
    paper = [load_world(name) for name in PAPER_WORLDS] if PAPER in families else []
    return suite + paper


def parse_args(argv):
    """Return the command line's options."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--n', type=int, default=60, help='worlds of the backslide suite')
    parser.add_argument('--seed', type=int, default=0, help='seed of the backslide suite')
    parser.add_argument('--families', default=','.join(FAMILIES),
                        help='comma-separated families (paper: two_walls and house)')
    parser.add_argument('--jobs', type=int, default=2, help='worker processes')
    args = parser.parse_args(argv)
    args.families = tuple(f.strip() for f in args.families.split(',') if f.strip())
    unknown = sorted(set(args.families) - set(FAMILIES))
    if unknown:
        parser.error(f'unknown families {unknown}: choose from {list(FAMILIES)}')
    if args.jobs < 1 or args.n < 1:
        parser.error('--jobs and --n must be positive')
    return args


def main(argv=None) -> int:
    """Run the worlds, print the lines, the tables and the summary; 0 unless a world broke."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    started = time.monotonic()
    worlds = worlds_of(args.n, args.seed, args.families)
    print(f'baseline_bench: {len(worlds)} worlds (backslide_suite({args.n}, {args.seed}), '
          f'families {",".join(args.families)}), {args.jobs} jobs', flush=True)
    order = {w.name: k for k, w in enumerate(worlds)}
    rows = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for future in as_completed([pool.submit(run_world, w) for w in worlds]):
            rows.append(future.result())
            print(world_line(rows[-1]), flush=True)
    rows.sort(key=lambda r: order[r['world']])
    print()
    print(HEADER)
    print(SUBHEADER)
    for family in args.families:
        members = [r for r in rows if r['family'] == family]
        if members:
            print(table_line(family, figures(members)))
    overall = figures(rows)
    print(table_line('all', overall))
    broken = [r['world'] for r in rows if r['message']]
    if broken:
        print(f'{len(broken)} worlds broke: {", ".join(broken)}')
    print(f'wall time {time.monotonic() - started:.0f} s')
    print('baseline_bench: ' + ' '.join(
        f'{key}={value:.3f}' if isinstance(value, float) else f'{key}={value}'
        for key, value in overall.items()))
    return 1 if broken else 0


if __name__ == '__main__':
    sys.exit(main())
