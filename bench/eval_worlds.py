"""
Evaluation beyond the two scenarios: the experiment on seeded random worlds it has never seen.

Runs the experiment core (:func:`ehpf_ros.experiment.run_experiment`, the nodes in this process,
lockstep) on ``worldgen.evaluation_suite(n, seed)`` (clutter, traps, narrow gaps, rooms in turn)
and prints per world and overall: whether attempt 1 and attempt 3 reached the goal, the ratios
attempt 1 / shortest, attempt 3 / shortest and global HPF / shortest, and the collisions. The
last line is the summary, ``eval_worlds: worlds=<n> success1=.. success3=.. ratio1=.. ratio3=..
ratio_hpf=..`` (ratios are means over the worlds where the attempt reached the goal).

    .venv/bin/python bench/eval_worlds.py [--n 12] [--seed 0] [--attempts 3] [--out DIR]

Targets of issue 7 (on two_walls and house): attempt 1 <= 1.5, attempt 3 <= 1.08 and the
global field path <= 1.25 times the shortest path.
"""

import argparse
import math
from pathlib import Path
import sys
import tempfile

from ehpf_ros.experiment import ExperimentConfig, isolate_dds, run_experiment
from ehpf_ros.worldgen import evaluation_suite, write_world

MAX_ATTEMPT_SIM_S = 400.0  # [s]


def ratio(length, shortest):
    """Return length / shortest, NaN when either is unknown."""
    if length is None or not shortest:
        return math.nan
    return length / shortest


def mean(values):
    """Return the mean of the finite values, NaN when there are none."""
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def evaluate(world_file: Path, out_dir: Path, attempts: int, seed: int) -> dict:
    """Run one world and return its figures."""
    run = run_experiment(ExperimentConfig(world=str(world_file), attempts=attempts,
                                          out_dir=out_dir, seed=seed, quiet=True,
                                          max_attempt_sim_s=MAX_ATTEMPT_SIM_S))
    results = run.results
    shortest = results['shortest_path_m']
    by_number = {a['attempt']: a for a in results['attempts']}
    first, last = by_number.get(1, {}), by_number.get(attempts, {})
    return {'world': results['world'], 'reached1': bool(first.get('reached_goal')),
            'reached3': bool(last.get('reached_goal')),
            'ratio1': ratio(first.get('path_length_m'), shortest)
            if first.get('reached_goal') else math.nan,
            'ratio3': ratio(last.get('path_length_m'), shortest)
            if last.get('reached_goal') else math.nan,
            'ratio_hpf': ratio(results['global_hpf']['path_length_m'], shortest),
            'collisions': sum(a['collisions'] for a in results['attempts']),
            'wall_s': run.wall_time_s, 'message': run.message.replace('\n', '; ')}


def main(argv=None) -> int:
    """Run the suite and print the table and the summary line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, default=12, help='worlds (default 12)')
    parser.add_argument('--seed', type=int, default=0, help='suite seed (default 0)')
    parser.add_argument('--attempts', type=int, default=3, help='attempts per world')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for the worlds and their results (default: a temp dir)')
    args = parser.parse_args(argv)
    isolate_dds()
    out = args.out or Path(tempfile.mkdtemp(prefix='ehpf_eval_'))
    rows = []
    header = (f"{'world':<22} {'goal 1':>6} {f'goal {args.attempts}':>6} {'x1':>6} "
              f"{f'x{args.attempts}':>6} {'x hpf':>6} {'coll.':>5} {'wall [s]':>8}")
    print(header)
    for world in evaluation_suite(args.n, args.seed):
        world_file = write_world(world, out / f'{world.name}.yaml')
        row = evaluate(world_file, out / world.name, args.attempts, args.seed)
        rows.append(row)
        print(f"{row['world']:<22} {'yes' if row['reached1'] else 'NO':>6} "
              f"{'yes' if row['reached3'] else 'NO':>6} {row['ratio1']:6.3f} "
              f"{row['ratio3']:6.3f} {row['ratio_hpf']:6.3f} {row['collisions']:5d} "
              f"{row['wall_s']:8.1f}" + (f"   {row['message']}" if row['message'] else ''),
              flush=True)
    n = len(rows)
    success1 = sum(r['reached1'] for r in rows) / n
    success3 = sum(r['reached3'] for r in rows) / n
    print(f'results and figures under {out}')
    print(f'eval_worlds: worlds={n} success1={success1:.2f} success3={success3:.2f} '
          f"ratio1={mean(r['ratio1'] for r in rows):.3f} "
          f"ratio3={mean(r['ratio3'] for r in rows):.3f} "
          f"ratio_hpf={mean(r['ratio_hpf'] for r in rows):.3f} "
          f"collisions={sum(r['collisions'] for r in rows)}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
