"""
Evaluation on seeded random worlds never seen before, each attempt against the best before it.

Runs the experiment core (:func:`ehpf_ros.evaluation.experiment.run_experiment`: the nodes in one
process, the simulator in lockstep, so that a run is a pure function of world, mode and seed) for
every world and mode of a suite, in ``--jobs`` worker processes, each on a DDS domain of its own.
It prints

* one line per run as it ends: world, mode, for every attempt goal yes/NO and its length over
  the exact shortest path for the disk, the backslide flag, collisions and wall seconds;
* a table per family and mode: runs, success per attempt (fraction of runs), backslides (runs
  with one), budget violations (explore), the mean ratio per attempt (over the attempts that
  reached the goal) and the worst ratio of the last attempt;
* one machine-readable line per mode, ``eval_worlds: suite=.. mode=.. runs=.. success1=..
  success2=.. success3=.. backslides=.. ratio1=.. ratio2=.. ratio3=.. worst3=.. collisions=..``
  (explore adds ``over_budget=..``), and the total wall time;
* for the classic suite also the table this bench printed before it knew modes and backslides
  (attempt 1, last attempt, global field, its summary line), once per mode;

and writes every run as a row of ``DIR/eval_rows.csv``, in suite order, so that two runs of the
bench can be diffed.

A *backslide* is an attempt k > 1 that fails after an earlier attempt reached the goal, or that
drives more than BACKSLIDE_TOLERANCE x the shortest earlier attempt that reached it. In explore
mode an attempt longer than (1 + explore budget) x that best earlier attempt is *over budget*;
the budget is the navigator's ``EXPLORE_BUDGET`` where it has one, else DEFAULT_EXPLORE_BUDGET,
and the bench says which (:mod:`ehpf_ros.evaluation.run_figures` judges, for the campaign too).

Suites: ``backslide`` (:func:`ehpf_ros.evaluation.worldgen.backslide_suite`: crossing walls, post
fields, rooms, U traps, zig-zag corridors, far doors; sensors of 180 to 360 degrees, radii 0.15 to
0.3 m; 60 worlds by default) and ``classic``
(:func:`ehpf_ros.evaluation.worldgen.evaluation_suite`: clutter, traps, gaps, rooms with two_walls'
robot and sensor; 12 by default)::

    .venv/bin/python bench/eval_worlds.py [--suite backslide|classic] [--n N] [--seed 0]
        [--attempts 3] [--modes explore,conservative] [--families posts,trap] [--jobs 2]
        [--out DIR]

``--suite classic --modes explore`` prints the classic table as it always was.
"""

import argparse
import csv
import math
import multiprocessing
import os
from pathlib import Path
import random
import sys
import tempfile
import time

from ehpf_ros.evaluation.experiment import ExperimentConfig, isolate_dds, MODES, run_experiment
from ehpf_ros.evaluation.run_figures import (BACKSLIDE_TOLERANCE, explore_budget, mean,
                                             summarise, worst)
from ehpf_ros.evaluation.worldgen import (BACKSLIDE_FAMILIES, backslide_suite, evaluation_suite,
                                          kind_of, KINDS, write_world)

MAX_ATTEMPT_SIM_S = 400.0  # [s]
SUITES = {'backslide': (backslide_suite, BACKSLIDE_FAMILIES, 60),
          'classic': (evaluation_suite, KINDS, 12)}  # builder, families, default size
# Valid Fast DDS domains that leave 0 to what is run by hand and 81..101 to campaigns.
DOMAIN_IDS = range(1, 81)
ROW_KEYS = ('index', 'world', 'family', 'mode', 'radius_m', 'fov_deg', 'range_m')  # of a task


def run_one(task: dict, keys=ROW_KEYS, add=None, **experiment) -> dict:
    """
    Run one world in one mode and return its row; an error becomes the row's message.

    The row begins with the task's ``keys``, then :func:`summarise`'s figures; a bench of its
    own passes more ExperimentConfig fields as ``experiment`` (simulator_overrides, pose_topic,
    ...) and adds figures of its own with ``add(row, task, results)``, before the wall time.
    """
    started = time.monotonic()
    try:
        run = run_experiment(ExperimentConfig(
            world=task['world_file'], attempts=task['attempts'], out_dir=Path(task['out_dir']),
            seed=task['seed'], mode=task['mode'], quiet=True,
            max_attempt_sim_s=MAX_ATTEMPT_SIM_S, **experiment))
        results, message = run.results, run.message
    except Exception as error:  # one broken run must not end a bench of a hundred
        results, message = {}, f'{type(error).__name__}: {error}'
    row = {key: task[key] for key in keys}
    row.update(summarise(results, task['attempts'], task['mode'], task['budget']))
    if add is not None:
        add(row, task, results)
    row['wall_s'] = time.monotonic() - started
    row['message'] = message.replace('\n', '; ')
    return row


def _start_worker(domains):
    """Take a DDS domain no other worker has, then let isolate_dds keep it."""
    os.environ['ROS_DOMAIN_ID'] = str(domains.get())
    isolate_dds()


def run_all(tasks: list[dict], jobs: int, run=run_one, domain_ids=DOMAIN_IDS):
    """
    Yield ``run(task)`` of every task as it finishes, in ``jobs`` spawned worker processes.

    ``run`` must be a module-level function (the workers import it); each worker takes a DDS
    domain of ``domain_ids`` no other has, and ``jobs == 1`` runs here, on one of them unless
    ROS_DOMAIN_ID is set.
    """
    system_random = random.SystemRandom()
    if jobs == 1:
        os.environ.setdefault('ROS_DOMAIN_ID', str(system_random.choice(domain_ids)))
        isolate_dds()
        yield from map(run, tasks)
        return
    context = multiprocessing.get_context('spawn')
    domains = context.Queue()
    # Distinct domains, drawn afresh per bench so that two benches on one machine rarely meet
    # (their namespaces keep them apart even then); one per worker, and a pool keeps its workers.
    for domain in system_random.sample(domain_ids, jobs):
        domains.put(domain)
    with context.Pool(jobs, initializer=_start_worker, initargs=(domains,)) as pool:
        yield from pool.imap_unordered(run, tasks)


def run_line(row: dict, attempts: int) -> str:
    """Return the line printed when a run ends."""
    cells = []
    for k in range(1, attempts + 1):
        goal = 'yes' if row[f'reached{k}'] else 'NO'
        cells.append(f'{k}: {goal:>3} {row[f"ratio{k}"]:5.3f}')
    flags = [f'{k}' for k in range(2, attempts + 1) if row[f'backslide{k}']]
    slide = f'BACKSLIDE@{",".join(flags)}' if flags else 'ok'
    budget = f' over budget x{row["over_budget"]}' if row['over_budget'] else ''
    return (f"{row['world']:<26} {row['mode']:<12} {'  '.join(cells)}  {slide:<13} "
            f"coll {row['collisions']:2d}  wall {row['wall_s']:5.1f} s{budget}"
            + (f"   {row['message']}" if row['message'] else ''))


def group_figures(rows: list[dict], attempts: int) -> dict:
    """Return runs, success and mean ratio per attempt, backslides, worst last ratio, ..."""
    n = len(rows)
    figures = {'runs': n, 'backslides': sum(r['backslide'] for r in rows),
               'over_budget': sum(r['over_budget'] for r in rows),
               'collisions': sum(r['collisions'] for r in rows),
               f'worst{attempts}': worst(r[f'ratio{attempts}'] for r in rows)}
    for k in range(1, attempts + 1):
        figures[f'success{k}'] = sum(r[f'reached{k}'] for r in rows) / n if n else math.nan
        figures[f'ratio{k}'] = mean(r[f'ratio{k}'] for r in rows)
    return figures


def family_table(rows: list[dict], families: tuple[str, ...], mode: str, attempts: int) -> str:
    """Return the table of one mode, one line per family and one for all of them."""
    ks = range(1, attempts + 1)
    header = (f"{'family':<10} {'mode':<12} {'runs':>4} "
              + ' '.join(f'{f"succ{k}":>6}' for k in ks)
              + f" {'backsl.':>7} {'over b.':>7} "
              + ' '.join(f'{f"ratio{k}":>6}' for k in ks) + f" {f'worst{attempts}':>6}")
    lines = [header]
    groups = [(f, [r for r in rows if r['family'] == f]) for f in families] + [('all', rows)]
    for family, members in groups:
        if not members:
            continue
        g = group_figures(members, attempts)
        over = f"{g['over_budget']:7d}" if mode == 'explore' else f"{'-':>7}"
        lines.append(f"{family:<10} {mode:<12} {g['runs']:4d} "
                     + ' '.join(f"{g[f'success{k}']:6.2f}" for k in ks)
                     + f" {g['backslides']:7d} {over} "
                     + ' '.join(f"{g[f'ratio{k}']:6.3f}" for k in ks)
                     + f" {g[f'worst{attempts}']:6.3f}")
    return '\n'.join(lines)


def summary_line(rows: list[dict], suite: str, mode: str, attempts: int) -> str:
    """Return the machine-readable line of one mode."""
    g = group_figures(rows, attempts)
    ks = range(1, attempts + 1)
    return (f'eval_worlds: suite={suite} mode={mode} runs={g["runs"]} '
            + ' '.join(f'success{k}={g[f"success{k}"]:.2f}' for k in ks)
            + f' backslides={g["backslides"]} '
            + ' '.join(f'ratio{k}={g[f"ratio{k}"]:.3f}' for k in ks)
            + f' worst{attempts}={g[f"worst{attempts}"]:.3f} collisions={g["collisions"]}'
            + (f' over_budget={g["over_budget"]}' if mode == 'explore' else ''))


def classic_table(rows: list[dict], attempts: int) -> str:
    """Return the table and summary line this bench printed before modes and backslides."""
    last = attempts
    lines = [f"{'world':<22} {'goal 1':>6} {f'goal {last}':>6} {'x1':>6} "
             f"{f'x{last}':>6} {'x hpf':>6} {'coll.':>5} {'wall [s]':>8}"]
    for row in rows:
        lines.append(f"{row['world']:<22} {'yes' if row['reached1'] else 'NO':>6} "
                     f"{'yes' if row[f'reached{last}'] else 'NO':>6} {row['ratio1']:6.3f} "
                     f"{row[f'ratio{last}']:6.3f} {row['ratio_hpf']:6.3f} "
                     f"{row['collisions']:5d} {row['wall_s']:8.1f}"
                     + (f"   {row['message']}" if row['message'] else ''))
    n = len(rows)
    lines.append(f'eval_worlds: worlds={n} '
                 f"success1={sum(r['reached1'] for r in rows) / n:.2f} "
                 f"success3={sum(r[f'reached{last}'] for r in rows) / n:.2f} "
                 f"ratio1={mean(r['ratio1'] for r in rows):.3f} "
                 f"ratio3={mean(r[f'ratio{last}'] for r in rows):.3f} "
                 f"ratio_hpf={mean(r['ratio_hpf'] for r in rows):.3f} "
                 f"collisions={sum(r['collisions'] for r in rows)}")
    return '\n'.join(lines)


def write_rows(rows: list[dict], path: Path, suite: str, seed: int) -> Path:
    """Write the rows as CSV, suite order, full float precision, so that runs can be diffed."""
    fields = ['suite', 'seed'] + [key for key in rows[0] if key != 'index']
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            writer.writerow({'suite': suite, 'seed': seed,
                             **{k: v for k, v in row.items() if k != 'index'}})
    return path


def parse_arguments(argv):
    """Return the command line's options, checked."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--suite', choices=sorted(SUITES), default='backslide',
                        help='world suite (default backslide)')
    parser.add_argument('--n', type=int, default=None,
                        help='worlds (default 60 for backslide, 12 for classic)')
    parser.add_argument('--seed', type=int, default=0, help='suite and experiment seed')
    parser.add_argument('--attempts', type=int, default=3, help='attempts per world')
    parser.add_argument('--modes', default=','.join(MODES),
                        help=f'comma-separated route evolution modes (default {",".join(MODES)})')
    parser.add_argument('--families', default='',
                        help='comma-separated families to keep (default all of the suite)')
    parser.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for the worlds, their results and eval_rows.csv '
                             '(default: a temp dir)')
    args = parser.parse_args(argv)
    _, families, default_n = SUITES[args.suite]
    args.n = default_n if args.n is None else args.n
    args.modes = tuple(m for m in args.modes.split(',') if m)
    args.families = tuple(f for f in args.families.split(',') if f) or families
    if not args.modes or set(args.modes) - set(MODES):
        parser.error(f'--modes takes some of {",".join(MODES)}, got {",".join(args.modes)}')
    if set(args.families) - set(families):
        parser.error(f'--families takes some of {",".join(families)} for suite {args.suite}')
    if not 1 <= args.jobs <= len(DOMAIN_IDS):
        parser.error(f'--jobs must lie in 1 .. {len(DOMAIN_IDS)}')
    if args.attempts < 1 or args.n < 1:
        parser.error('--n and --attempts must be at least 1')
    return args


def main(argv=None) -> int:
    """Run the suite in both modes and print the run lines, tables and summary lines."""
    args = parse_arguments(argv)
    started = time.monotonic()
    out = args.out or Path(tempfile.mkdtemp(prefix='ehpf_eval_'))
    budget, budget_source = explore_budget()
    build, _, _ = SUITES[args.suite]
    # The whole suite is drawn and then filtered, so a world keeps its name and index.
    worlds = [w for w in build(args.n, args.seed) if kind_of(w.name) in args.families]
    tasks = []
    for index, world in enumerate(worlds):
        world_file = write_world(world, out / f'{world.name}.yaml')
        for mode in args.modes:
            tasks.append({'index': index, 'world': world.name, 'family': kind_of(world.name),
                          'mode': mode, 'radius_m': world.robot_radius_m,
                          'fov_deg': round(math.degrees(world.sensor.fov_rad)),
                          'range_m': world.sensor.range_m, 'world_file': str(world_file),
                          'out_dir': str(out / f'{world.name}_{mode}'), 'seed': args.seed,
                          'attempts': args.attempts, 'budget': budget})
    if 'explore' in args.modes:
        print(f'explore budget {budget:g} ({budget_source}); backslide beyond '
              f'{BACKSLIDE_TOLERANCE:g} x the best earlier attempt', flush=True)
    print(f'{args.suite} suite: {len(worlds)} worlds x {len(args.modes)} modes on '
          f'{args.jobs} jobs', flush=True)
    rows = []
    for row in run_all(tasks, args.jobs):
        rows.append(row)
        print(run_line(row, args.attempts), flush=True)
    rows.sort(key=lambda r: (r['index'], args.modes.index(r['mode'])))
    csv_path = write_rows(rows, out / 'eval_rows.csv', args.suite, args.seed)
    for mode in args.modes:
        print()
        print(family_table([r for r in rows if r['mode'] == mode], args.families, mode,
                           args.attempts))
    if args.suite == 'classic':
        for mode in args.modes:
            print(f'\nclassic table, {mode}:')
            print(classic_table([r for r in rows if r['mode'] == mode], args.attempts))
    print(f'\nresults and figures under {out}, rows in {csv_path}')
    for mode in args.modes:
        print(summary_line([r for r in rows if r['mode'] == mode], args.suite, mode,
                           args.attempts))
    print(f'eval_worlds: wall time {time.monotonic() - started:.0f} s on {args.jobs} jobs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
