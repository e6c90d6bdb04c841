"""
Faults through the real nodes: what a noisy lidar, a lossy link and a drifting odometry cost.

Every run is the experiment core (:func:`ehpf_ros.evaluation.experiment.run_experiment`: the
nodes in one process, the simulator in lockstep) with one of the simulator's faults set, the
others off, in ``--jobs`` worker processes on DDS domains of their own (the helpers of
``bench/eval_worlds.py``). Planner and optimiser take their pose from ``estimated/odom``, the
simulator's odometry seen from the world file's frame, so that odometry noise and drift reach
them (without odometry faults it is the ground truth, bit for bit); lengths, contacts and where
an attempt ended are the ground truth's. The faults and their levels (``--levels`` picks some):

* ``range_noise``: Gaussian noise on every return, sigma [m];
* ``dropout``: share of the beams that read NaN;
* ``spurious``: share of the beams that read a spurious return short of what they would see;
* ``scans_lost``: share of the scans lost on the way to planner and optimiser;
* ``odom_noise``: white noise on the odometry's x, y [m] and yaw [rad], the same sigma;
* ``odom_drift``: scale error of the distance counted [fraction] with a heading drift of half
  that in rad per metre driven (0.02: 2 % too far, 0.01 rad/m);
* ``cmd_lost``: share of the cmd_vel messages lost on the way (the robot goes on with the one
  before, until the simulator's cmd_timeout_s);
* ``scan_latency``: every scan delivered this late [s], stamped when it was taken (the robot
  drives on with the command before meanwhile).

The worlds are two_walls, house and the first ten of ``backslide_suite(60, 0)`` (the eval
bench's suite and seed: every family, two fields of view). It prints one line per run and one
table, a line per fault and level over all worlds: runs, success of attempts 1 and 3 (the planner
reached the goal and the true end lies within END_TOLERANCE_M of it), contacts with walls,
the mean ratio to the exact shortest path for the disk of attempts 1 and 3 (over those that
succeeded), and the worst true distance from the goal at an attempt's end::

    .venv/bin/python bench/fault_bench.py [--jobs 2] [--worlds two_walls,house,suite]
        [--levels clean,range_noise=0.02,dropout] [--attempts 3] [--seed 0] [--quick]
        [--out DIR]

``--quick`` runs two_walls and house at the target levels only. The targets are printed under
the table: success of at least 95 % with 2 cm range noise, 30 % beam dropout and 20 % of the
scans lost, and no contact at any level up to those.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import tempfile
import time

import eval_worlds
import numpy as np

from ehpf_ros.evaluation.worldgen import backslide_suite, kind_of, write_world
from ehpf_ros.nodes.simulator import ESTIMATE_TOPIC
from ehpf_ros.world.model import load_world

END_TOLERANCE_M = 0.3  # [m] an attempt the planner ended at the goal must truly end this near
SUITE_SEED, SUITE_WORLDS = 0, 10  # the first ten of the eval bench's backslide suite
NAMED_WORLDS = ('two_walls', 'house')
DOMAIN_IDS = range(150, 200)  # DDS domains of this bench's workers
# [s] wall time an attempt may take: the bench judges by simulated time (the eval bench's
# bound); the wall bound only catches a stalled system, and a loaded machine is no stall.
MAX_ATTEMPT_WALL_S = 3600.0
ROW_KEYS = ('world', 'family', 'fault', 'level')  # of a task, the first of its row


def _odom_noise(sigma):
    return {'odom_noise_std_m': sigma, 'odom_noise_std_rad': sigma}


def _odom_drift(scale):
    return {'odom_scale_error': scale, 'odom_yaw_drift_rad_per_m': scale / 2.0}


# fault -> (simulator parameters of a level, levels, unit of a level)
FAULTS = {
    'range_noise': (lambda v: {'range_noise_std_m': v}, (0.01, 0.02, 0.05), 'm'),
    'dropout': (lambda v: {'dropout_probability': v}, (0.1, 0.3, 0.5), ''),
    'spurious': (lambda v: {'spurious_probability': v}, (0.002, 0.01, 0.03), ''),
    'scans_lost': (lambda v: {'scan_loss_probability': v}, (0.1, 0.2, 0.3), ''),
    'odom_noise': (_odom_noise, (0.01, 0.03), 'm, rad'),
    'odom_drift': (_odom_drift, (0.01, 0.03), ''),
    'cmd_lost': (lambda v: {'cmd_vel_loss_probability': v}, (0.1, 0.3), ''),
    'scan_latency': (lambda v: {'scan_latency_s': v}, (0.05, 0.1, 0.2), 's'),
}
TARGET_LEVELS = (('range_noise', 0.02), ('dropout', 0.3), ('scans_lost', 0.2))
TARGET_SUCCESS = 0.95
CLEAN = ('clean', 0.0)


def all_levels() -> list[tuple[str, float]]:
    """Return every (fault, level) of the full bench, clean first."""
    return [CLEAN] + [(fault, level) for fault, (_, levels, _) in FAULTS.items()
                      for level in levels]


def parse_levels(text: str) -> list[tuple[str, float]]:
    """Return the (fault, level) pairs of ``clean,range_noise=0.02,dropout`` (all its levels)."""
    chosen = []
    for item in (t.strip() for t in text.split(',') if t.strip()):
        name, _, value = item.partition('=')
        if name == 'clean':
            chosen.append(CLEAN)
        elif name not in FAULTS:
            raise ValueError(f'unknown fault {name!r}: one of clean, {", ".join(FAULTS)}')
        elif value:
            chosen.append((name, float(value)))
        else:
            chosen.extend((name, level) for level in FAULTS[name][1])
    return chosen


def overrides(fault: str, level: float) -> dict:
    """Return the simulator parameters of one fault at one level."""
    return {} if fault == 'clean' else FAULTS[fault][0](level)


def bench_worlds(names: list[str], folder: Path) -> list[tuple[str, str, str]]:
    """Return (name, family, world file or name) of the worlds asked for ('suite': the ten)."""
    worlds = []
    for name in names:
        if name == 'suite':
            for world in backslide_suite(60, SUITE_SEED)[:SUITE_WORLDS]:
                worlds.append((world.name, kind_of(world.name),
                               str(write_world(world, folder / f'{world.name}.yaml'))))
        else:
            worlds.append((load_world(name).name, 'named', name))
    return worlds


def end_errors(results: dict, world_file: str, attempts: int) -> list[float]:
    """Return per attempt the true distance [m] from its last pose to the goal (NaN: none)."""
    goal = np.asarray(load_world(world_file).goal, dtype=float)
    by_number = {a['attempt']: a for a in results.get('attempts', [])}
    errors = []
    for k in range(1, attempts + 1):
        path = np.asarray(by_number.get(k, {}).get('path') or [], dtype=float)
        errors.append(float(np.linalg.norm(path[-1] - goal)) if len(path) else math.nan)
    return errors


def add_ends(row: dict, task: dict, results: dict):
    """Add per attempt the true end's distance from the goal and success (reached, near)."""
    for k, error in enumerate(end_errors(results, task['world_file'], task['attempts']), 1):
        row[f'end_error{k}'] = error
        row[f'success{k}'] = row[f'reached{k}'] and error <= END_TOLERANCE_M


def run_fault(task: dict) -> dict:
    """Run one world with one fault at one level; return its row (an error: its message)."""
    return eval_worlds.run_one(task, ROW_KEYS, add_ends, max_attempt_wall_s=MAX_ATTEMPT_WALL_S,
                               simulator_overrides=overrides(task['fault'], task['level']),
                               pose_topic=ESTIMATE_TOPIC)


def run_line(row: dict, attempts: int) -> str:
    """Return the line printed when a run ends."""
    cells = ' '.join(f"{k}: {'yes' if row[f'success{k}'] else 'NO':>3} {row[f'ratio{k}']:5.3f}"
                     for k in range(1, attempts + 1))
    return (f"{row['fault']:<11} {row['level']:<5g} {row['world']:<26} {cells}  "
            f"coll {row['collisions']:2d}  wall {row['wall_s']:5.1f} s"
            + (f"   {row['message'][:200]}" if row['message'] else ''))


def level_figures(rows: list[dict], attempts: int) -> dict:
    """Return runs, success of attempts 1 and last, contacts, mean ratios, worst end error."""
    n = len(rows)
    last = attempts
    return {'runs': n,
            'success1': sum(r['success1'] for r in rows) / n,
            'success_last': sum(r[f'success{last}'] for r in rows) / n,
            'collisions': sum(r['collisions'] for r in rows),
            'ratio1': eval_worlds.mean(r['ratio1'] if r['success1'] else math.nan for r in rows),
            'ratio_last': eval_worlds.mean(r[f'ratio{last}'] if r[f'success{last}'] else math.nan
                                           for r in rows),
            'worst_end_m': eval_worlds.worst(r[f'end_error{k}'] for r in rows
                                             for k in range(1, attempts + 1))}


def table(rows: list[dict], levels: list[tuple[str, float]], attempts: int) -> str:
    """Return the table: one line per fault and level, over every world run."""
    last = attempts
    width = max(len(name) for name in FAULTS)
    lines = [f"{'fault':<{width}} {'level':>6} {'runs':>4} {'succ1':>6} {f'succ{last}':>6} "
             f"{'coll.':>5} {'ratio1':>6} {f'ratio{last}':>6} {'worst end [m]':>13}"]
    for fault, level in levels:
        members = [r for r in rows if (r['fault'], r['level']) == (fault, level)]
        if not members:
            continue
        g = level_figures(members, attempts)
        lines.append(f"{fault:<{width}} {level:6g} {g['runs']:4d} {g['success1']:6.2f} "
                     f"{g['success_last']:6.2f} {g['collisions']:5d} {g['ratio1']:6.3f} "
                     f"{g['ratio_last']:6.3f} {g['worst_end_m']:13.3f}")
    return '\n'.join(lines)


def target_lines(rows: list[dict], attempts: int) -> list[str]:
    """Return one line per target: met or missed, with the figures."""
    lines = []
    for fault, level in TARGET_LEVELS:
        members = [r for r in rows if (r['fault'], r['level']) == (fault, level)]
        if not members:
            continue
        g = level_figures(members, attempts)
        worst = min(g['success1'], g['success_last'])
        lines.append(f"target {fault} {level:g}: success >= {TARGET_SUCCESS:.2f}: "
                     f"{'met' if worst >= TARGET_SUCCESS else 'MISSED'} ({worst:.2f})")
    for fault, level in TARGET_LEVELS:
        upto = [r for r in rows if r['fault'] == 'clean'
                or (r['fault'] == fault and r['level'] <= level)]
        if upto:
            contacts = sum(r['collisions'] for r in upto)
            lines.append(f'target {fault} up to {level:g}: no contact: '
                         f"{'met' if contacts == 0 else 'MISSED'} ({contacts})")
    return lines


def parse_arguments(argv):
    """Return the command line's options, checked."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--worlds', default='two_walls,house,suite',
                        help="comma-separated world names or files, 'suite' for the ten "
                        'suite worlds (default two_walls,house,suite)')
    parser.add_argument('--levels', default='',
                        help='comma-separated faults (every level) or fault=level, and clean '
                        f'(default all: {", ".join(FAULTS)} and clean)')
    parser.add_argument('--attempts', type=int, default=3, help='attempts per run (default 3)')
    parser.add_argument('--seed', type=int, default=0, help='experiment seed (default 0)')
    parser.add_argument('--quick', action='store_true',
                        help='two_walls and house, clean and the target levels only')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for the worlds and results (default: a temp dir)')
    args = parser.parse_args(argv)
    if args.quick:
        args.worlds = ','.join(NAMED_WORLDS)
        targets = [f'{fault}={level:g}' for fault, level in TARGET_LEVELS]
        args.levels = args.levels or ','.join(['clean'] + targets)
    try:
        args.levels = parse_levels(args.levels) if args.levels else all_levels()
    except ValueError as error:
        parser.error(str(error))
    args.worlds = [w for w in args.worlds.split(',') if w]
    if not 1 <= args.jobs <= len(DOMAIN_IDS):
        parser.error(f'--jobs must lie in 1 .. {len(DOMAIN_IDS)}')
    if args.attempts < 1 or not args.worlds or not args.levels:
        parser.error('--attempts, --worlds and --levels must ask for something')
    return args


def main(argv=None) -> int:
    """Run every world at every fault level and print the run lines, the table and targets."""
    args = parse_arguments(argv)
    started = time.monotonic()
    out = args.out or Path(tempfile.mkdtemp(prefix='ehpf_faults_'))
    worlds = bench_worlds(args.worlds, out)
    # The experiment's default mode, explore; no bench budget, so no run is over one.
    tasks = [{'world': name, 'family': family, 'world_file': world_file, 'fault': fault,
              'level': level, 'attempts': args.attempts, 'seed': args.seed,
              'mode': 'explore', 'budget': math.inf,
              'out_dir': str(out / f'{name}_{fault}_{level:g}')}
             for fault, level in args.levels for name, family, world_file in worlds]
    print(f'{len(worlds)} worlds x {len(args.levels)} fault levels on {args.jobs} jobs',
          flush=True)
    rows = []
    for row in eval_worlds.run_all(tasks, args.jobs, run_fault, DOMAIN_IDS):
        rows.append(row)
        print(run_line(row, args.attempts), flush=True)
    print()
    print(table(rows, args.levels, args.attempts))
    print()
    print('\n'.join(target_lines(rows, args.attempts)))
    print(f'\nresults under {out}; fault_bench: wall time {time.monotonic() - started:.0f} s on '
          f'{args.jobs} jobs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
