"""
The campaign against its runs one by one: wall time, identical rows, an interrupted resume.

Draws ``--n`` worlds of the backslide suite (``--generate mix:N``) and runs every world x mode
with ``--attempts`` three ways, each into a folder of its own under ``--out``:

* one by one in this process (the sequential total);
* as a campaign on a local Dask cluster of ``--workers`` processes;
* as the ``campaign`` command in a subprocess, interrupted (SIGTERM) once half of its runs are
  done, then resumed in this process on a local cluster.

The first two are timed side by side: the worlds are cut into ``--blocks`` blocks, and each
block runs one by one and as a campaign (a local cluster of its own, started and closed within
its time), in turn first and second, so that a machine whose speed drifts in the meantime (these
are shared) weighs on both totals alike. It prints both wall times and their ratio (target at
most TARGET_RATIO), each block's with the share of CPU time the hypervisor stole meanwhile
(Linux ``/proc/stat``: on a virtual machine whose host is busy, two cores busy do not get twice
the CPU of one) and the machine's floor: the same ratio for copies of a CPU-bound Python loop,
one per worker against one alone, taken before the block and after it (what no scheduling can
beat where the cores share caches or a clock that boosts one busy core higher), whether the
rows of the campaign and of the resumed campaign equal those of the runs one by one (all but
the wall times), and how many runs the resumed campaign skipped::

    .venv/bin/python bench/campaign_bench.py [--n 100] [--blocks 5] [--max-blocks K]
        [--modes explore,conservative] [--attempts 3] [--workers N] [--seed 0] [--out DIR]
        [--identity-only]

With ``--max-blocks K`` it times at most K blocks not timed yet and stops; the same command
into the same ``--out`` times the next ones (the blocks timed are kept in TIMINGS_FILE), and the
one that times the last block goes on to the interrupted campaign and the figures.

``--identity-only`` times nothing: it completes the campaign on the local cluster in
``--out``/campaign (runs done there before are kept, as a campaign resumes), interrupts and
resumes the campaign command in ``--out``/resumed, and compares the resumed campaign's rows with
the campaign's, and those of the runs done one by one in ``--out``/sequential (by an earlier,
unfinished timing) with the campaign's rows of the same runs. For a machine that cannot be left
idle for the side-by-side timing, or a check of resuming alone.
"""

import argparse
import json
import multiprocessing
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from ehpf_ros.evaluation import campaign
from ehpf_ros.evaluation.campaign_report import without_timing
from ehpf_ros.evaluation.experiment import MODES

TARGET_RATIO = 0.6  # campaign wall time over the sequential total, on this machine's cores
POLL_S = 1.0  # [s] between looks at the interrupted campaign's folders
INTERRUPT_GRACE_S = 120.0  # [s] an interrupted campaign may take to close its cluster
TIMINGS_FILE = 'block_timings.json'  # in --out: the blocks timed so far, and for what settings
STAT_FILE = Path('/proc/stat')  # Linux: CPU ticks per state since boot, steal the 8th
CONTROL_LOOPS = 10_000_000  # iterations of the control loop (about 1 s of one core)
CONTROL_ROUNDS = 3  # control loops alone and together, before a block and after it


def campaign_argv(args, out: Path) -> list[str]:
    """Return the campaign command line of the bench's runs, writing into ``out``."""
    return ['--out', str(out), '--generate', f'mix:{args.n}', '--world-seed', str(args.seed),
            '--seeds', str(args.seed), '--modes', ','.join(args.modes),
            '--attempts', str(args.attempts), '--workers', str(args.workers)]


def tasks_for(args, out: Path):
    """Return the campaign's tasks as the command would build them (worlds are written)."""
    return campaign.parse_arguments(campaign_argv(args, out))[1]


def cpu_ticks() -> tuple[int, int] | None:
    """Return the CPU ticks stolen by the hypervisor and all ticks since boot; None off Linux."""
    try:
        fields = STAT_FILE.read_text().split('\n', 1)[0].split()
    except OSError:
        return None
    # cpu user nice system idle iowait irq softirq steal ...: summed over the cores.
    ticks = [int(value) for value in fields[1:9]]
    return ticks[7], sum(ticks)


def timed(tasks, out, runner):
    """Run a campaign pass; return it, its wall time [s] and the CPU share stolen meanwhile."""
    before = cpu_ticks()
    started = time.monotonic()
    result = campaign.run_campaign(tasks, out, runner)
    seconds = time.monotonic() - started
    after = cpu_ticks()
    stolen = None if before is None or after is None or after[1] == before[1] else \
        (after[0] - before[0]) / (after[1] - before[1])
    return result, seconds, stolen


def world_blocks(tasks, blocks: int) -> list[list[int]]:
    """Return the task positions cut into ``blocks`` runs of whole worlds (all their modes)."""
    worlds = list(dict.fromkeys(task.world for task in tasks))
    cut = [worlds[k * len(worlds) // blocks:(k + 1) * len(worlds) // blocks]
           for k in range(blocks)]
    return [[i for i, task in enumerate(tasks) if task.world in chosen]
            for chosen in cut if chosen]


def settings_of(args) -> dict:
    """Return what a folder's block timings hold for: a rerun must ask for the same."""
    return {'n': args.n, 'blocks': args.blocks, 'modes': list(args.modes),
            'attempts': args.attempts, 'workers': args.workers, 'seed': args.seed}


def read_timings(args, out: Path) -> dict:
    """Return the block timings kept in ``out`` by an earlier run of the same settings."""
    path = out / TIMINGS_FILE
    if not path.exists():
        return {}
    kept = json.loads(path.read_text())
    if kept.get('settings') != settings_of(args):
        sys.exit(f'campaign_bench: {path} holds timings of {kept.get("settings")}, not of '
                 f'{settings_of(args)}: use another --out')
    return {int(k): v for k, v in kept['blocks'].items()}


def spin(loops: int) -> int:
    """Burn CPU in pure Python: the control workload of :func:`pairing_ratio`."""
    total = 0
    for i in range(loops):
        total += i * i % 7
    return total


def pairing_ratio(workers: int, rounds: int = CONTROL_ROUNDS) -> float:
    """
    Return the wall time of ``workers`` copies of a CPU-bound loop at once over ``workers`` x one.

    What this machine's cores give that many processes of plain arithmetic now (1 / workers on
    as many idle cores of their own; more where a clock boosts fewer busy cores, or the host is
    busy). Runs that also contend for caches and memory slow each other more than this.
    """
    context = multiprocessing.get_context('spawn')
    alone = together = 0.0
    with context.Pool(workers) as pool:
        pool.map(spin, [1000] * workers)  # every worker started
        for _ in range(rounds):
            started = time.monotonic()
            pool.apply(spin, (CONTROL_LOOPS,))
            alone += time.monotonic() - started
            started = time.monotonic()
            pool.map(spin, [CONTROL_LOOPS] * workers, chunksize=1)
            together += time.monotonic() - started
    return together / (workers * alone)


def stolen_text(block: dict) -> str:
    """Return what the hypervisor took of the CPU during a block's passes, where it was read."""
    shares = [(name, block.get(f'{name}_stolen')) for name in ('sequential', 'campaign')]
    known = [f'{name} {share:.0%}' for name, share in shares if share is not None]
    return f' (CPU stolen by the hypervisor: {", ".join(known)})' if known else ''


def floor_text(block: dict) -> str:
    """Return the machine's pairing ratio about a block (:func:`pairing_ratio`), if measured."""
    return f', machine floor {block["floor"]:.3f}' if 'floor' in block else ''


def fresh(tasks):
    """Remove what an interrupted block left of these runs: its time is taken from nothing."""
    for task in tasks:
        shutil.rmtree(task.out_dir, ignore_errors=True)


def side_by_side(args, out: Path):
    """
    Run every block one by one and as a campaign, alternating which goes first.

    A block's times are kept in ``out``/TIMINGS_FILE as soon as both its passes ended, so that
    a rerun into the same folder (after ``--max-blocks``, or an interruption) times only the
    blocks left. Return (sequential, campaign, timings), both passes read back from their
    folders once every block ran (None before), and per block timed its runs, sequential and
    campaign wall times [s].
    """
    sequential_tasks = tasks_for(args, out / 'sequential')
    campaign_tasks = tasks_for(args, out / 'campaign')
    timings = read_timings(args, out)
    blocks = world_blocks(sequential_tasks, args.blocks)
    started = 0
    for number, block in enumerate(blocks):
        if number in timings:
            continue
        if args.max_blocks is not None and started == args.max_blocks:
            break
        started += 1
        chosen = ([sequential_tasks[i] for i in block], [campaign_tasks[i] for i in block])
        fresh(chosen[0] + chosen[1])
        passes = {
            'sequential': lambda: timed(chosen[0], out / 'sequential', campaign.run_here())[1:],
            'campaign': lambda: timed(chosen[1], out / 'campaign',
                                      campaign.run_on_dask(workers=args.workers))[1:]}
        order = ('sequential', 'campaign') if number % 2 == 0 else ('campaign', 'sequential')
        floor_before = pairing_ratio(args.workers)
        measured = {name: passes[name]() for name in order}
        floor = (floor_before + pairing_ratio(args.workers)) / 2.0
        timings[number] = {'runs': len(block), 'first': order[0], 'floor': floor,
                           **{name: measured[name][0] for name in order},
                           **{f'{name}_stolen': measured[name][1] for name in order}}
        (out / TIMINGS_FILE).write_text(json.dumps(
            {'settings': settings_of(args), 'blocks': timings}, indent=1) + '\n')
    for number in sorted(timings):
        block = timings[number]
        print(f'campaign_bench: block {number + 1} of {len(blocks)}: {block["runs"]} runs, '
              f'{block["first"]} first: sequential {block["sequential"]:.1f} s, campaign '
              f'{block["campaign"]:.1f} s, ratio {block["campaign"] / block["sequential"]:.3f}'
              f'{floor_text(block)}{stolen_text(block)}', flush=True)
    if len(timings) < len(blocks):
        return None, None, timings
    # Every run is done: these only read the rows back and write each pass's table and figure.
    sequential = campaign.run_campaign(sequential_tasks, out / 'sequential', campaign.run_here())
    parallel = campaign.run_campaign(campaign_tasks, out / 'campaign',
                                     campaign.run_on_dask(workers=args.workers))
    return sequential, parallel, timings


def interrupt_halfway(args, out: Path) -> tuple[int, int]:
    """Start the campaign command, SIGTERM it once half its runs are done; return (code, done)."""
    tasks = tasks_for(args, out)
    half = max(1, len(tasks) // 2)
    command = [sys.executable, '-m', 'ehpf_ros.evaluation.campaign', *campaign_argv(args, out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    while process.poll() is None:
        if sum(campaign.run_state(t)[0] is not campaign.RunState.PENDING for t in tasks) >= half:
            process.send_signal(signal.SIGTERM)
            break
        time.sleep(POLL_S)
    try:
        code = process.wait(timeout=INTERRUPT_GRACE_S)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        code = process.wait()
    done = sum(campaign.run_state(t)[0] is not campaign.RunState.PENDING for t in tasks)
    return code, done


def run_key(row: dict) -> tuple:
    """Return what names a row: its run (world, mode, seed) and attempt."""
    return row['world'], row['mode'], row['seed'], row['attempt']


def resume_check(args, out: Path, reference: list[dict]) -> tuple[bool, str]:
    """Interrupt the campaign command halfway and resume it; return (rows equal, said, it)."""
    runs = args.n * len(args.modes)
    fresh(tasks_for(args, out / 'resumed'))  # the interruption cuts a campaign from nothing
    code, done = interrupt_halfway(args, out / 'resumed')
    resumed, resumed_s, _ = timed(tasks_for(args, out / 'resumed'), out / 'resumed',
                                  campaign.run_on_dask(workers=args.workers))
    same = without_timing(resumed.rows) == reference
    return same, (f'interrupted with {done} of {runs} runs finished (exit {code}); resumed in '
                  f'{resumed_s:.1f} s: {resumed.skipped} skipped, {resumed.ran} run; rows '
                  f'identical: {"yes" if same else "NO"}'), resumed


def identity_main(args, out: Path) -> int:
    """Check identical rows without timing (``--identity-only``); return 0 if all are equal."""
    parallel = campaign.run_campaign(tasks_for(args, out / 'campaign'), out / 'campaign',
                                     campaign.run_on_dask(workers=args.workers))
    reference = without_timing(parallel.rows)
    by_run = {run_key(row): row for row in reference}
    done = [task for task in tasks_for(args, out / 'sequential')
            if campaign.run_state(task)[0] is campaign.RunState.DONE]
    same_sequential = True
    if done:  # read back only: every one of them is done
        sequential = without_timing(
            campaign.run_campaign(done, out / 'sequential', campaign.run_here()).rows)
        same_sequential = all(by_run.get(run_key(row)) == row for row in sequential)
        print(f'campaign_bench: the {len(done)} runs done one by one in {out / "sequential"}: '
              f'rows identical to the campaign\'s: {"yes" if same_sequential else "NO"} '
              f'({len(sequential)} rows)')
    print(f'campaign_bench: campaign on the local cluster: {len(parallel.rows)} rows, '
          f'{parallel.skipped} runs kept from before, {parallel.ran} run, '
          f'{parallel.failed} failed')
    same_resumed, said, resumed = resume_check(args, out, reference)
    print(f'campaign_bench: {said}')
    print(f'campaign_bench: runs={args.n * len(args.modes)} identical_sequential='
          f'{same_sequential} sequential_runs={len(done)} resumed_skipped={resumed.skipped} '
          f'identical_resumed={same_resumed}')
    return 0 if same_sequential and same_resumed else 1


def parse_arguments(argv):
    """Return the command line's options, checked."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--n', type=int, default=100, help='worlds (default 100)')
    parser.add_argument('--blocks', type=int, default=5,
                        help='blocks of worlds timed side by side (default 5)')
    parser.add_argument('--modes', default=','.join(MODES), help='comma-separated modes')
    parser.add_argument('--attempts', type=int, default=3, help='attempts per run')
    parser.add_argument('--workers', type=int, default=os.cpu_count(),
                        help='local cluster processes (default: one per core)')
    parser.add_argument('--seed', type=int, default=0, help='world and experiment seed')
    parser.add_argument('--max-blocks', type=int, default=None,
                        help='time at most this many blocks not timed yet, then stop (a rerun '
                        'into the same --out goes on)')
    parser.add_argument('--identity-only', action='store_true',
                        help='time nothing: complete the campaign, interrupt and resume one, '
                        'compare the rows')
    parser.add_argument('--out', type=Path, default=None, help='folder (default: a temp dir)')
    args = parser.parse_args(argv)
    args.modes = tuple(m for m in args.modes.split(',') if m)
    if min(args.n, args.blocks, args.attempts, args.workers) < 1:
        parser.error('--n, --blocks, --attempts and --workers must be at least 1')
    if args.max_blocks is not None and args.max_blocks < 1:
        parser.error('--max-blocks must be at least 1')
    args.blocks = min(args.blocks, args.n)
    return args


def main(argv=None) -> int:
    """Run the three ways and print the figures."""
    args = parse_arguments(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix='ehpf_campaign_bench_'))
    runs = args.n * len(args.modes)
    print(f'campaign_bench: {args.n} worlds x {len(args.modes)} modes x {args.attempts} '
          f'attempts = {runs} runs, {args.workers} workers, out {out}', flush=True)
    if args.identity_only:
        return identity_main(args, out)
    sequential, parallel, timings = side_by_side(args, out)
    if sequential is None:
        print(f'campaign_bench: {len(timings)} of {args.blocks} blocks timed; the same command '
              'times the rest')
        return 0
    sequential_s = sum(block['sequential'] for block in timings.values())
    parallel_s = sum(block['campaign'] for block in timings.values())
    reference = without_timing(sequential.rows)
    same = without_timing(parallel.rows) == reference
    print(f'campaign_bench: sequential (one by one in this process): {sequential_s:.1f} s')
    print(f'campaign_bench: campaign (local clusters of {args.workers}, one per block): '
          f'{parallel_s:.1f} s')
    print(f'campaign_bench: ratio {parallel_s / sequential_s:.3f} (target <= {TARGET_RATIO})')
    print(f'campaign_bench: rows identical: {"yes" if same else "NO"} '
          f'({len(parallel.rows)} rows; failed {sequential.failed} / {parallel.failed})')
    same_resumed, said, resumed = resume_check(args, out, reference)
    print(f'campaign_bench: {said}')
    print(f'campaign_bench: runs={runs} sequential_s={sequential_s:.1f} '
          f'campaign_s={parallel_s:.1f} ratio={parallel_s / sequential_s:.3f} '
          f'identical={same} resumed_skipped={resumed.skipped} identical_resumed={same_resumed}')
    return 0 if same and same_resumed else 1


if __name__ == '__main__':
    sys.exit(main())
