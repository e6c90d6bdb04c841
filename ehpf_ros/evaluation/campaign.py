"""
The ``campaign`` command: every world x mode x seed of a study, in parallel and resumable.

``campaign --out DIR [--generate FAMILY:COUNT ...] [--world-seed S] [--world-dir DIR ...]
[--world FILE ...] [--seeds 0,1] [--modes explore,conservative] [--attempts 3] [--workers N]
[--scheduler tcp://HOST:8786] [--retry-failed]``

Worlds come from :mod:`ehpf_ros.evaluation.worldgen` (``FAMILY:COUNT``: COUNT worlds of one
family with the backslide suite's sensors and robot radii, ``mix:COUNT`` for the suite itself,
or ``changing:COUNT`` for :mod:`ehpf_ros.evaluation.changing_worlds`' suite; written to
DIR/worlds), from folders of world files and from single world files (a world made
from a map is a world file too). Every combination of world, mode and seed is one run of the
experiment (:func:`ehpf_ros.evaluation.experiment.run_experiment`, the nodes in one process in
lockstep, so that a run is a pure function of world, mode, seed and attempts) in its own folder
DIR/runs/<world>__<mode>__s<seed>.

Runs go to Dask: a local cluster of ``--workers`` spawned processes of one thread each (the
default, one per core), or the existing cluster whose scheduler ``--scheduler`` names. Every
worker takes a DDS domain of DOMAIN_IDS of its own and discovers on its machine only.

A run is *done* when its results.json is valid and belongs to it (world, seed, mode, attempts);
it is *failed* when it raised (DIR/runs/../error.txt says how), left no valid results, or had
an attempt cut at the wall-time bound (which depends on the machine, not on the run). A rerun
skips done and failed runs and runs the rest (those an interruption left); ``--retry-failed``
reruns the failed ones too. The experiment writes results.json atomically, so an interrupted
run never looks done. A progress line on stderr counts the runs done, the failures and the
time left. At the end DIR/campaign.csv holds one row per run and attempt
(:mod:`ehpf_ros.evaluation.campaign_report`) and DIR/campaign.png its summary figure.
"""

from __future__ import annotations

import argparse
from contextlib import contextmanager
from dataclasses import dataclass
from enum import Enum
import importlib.util
import json
import os
from pathlib import Path
import signal
import sys
import time
import zlib

from ehpf_ros.evaluation.campaign_report import (attempt_rows, draw_campaign, Progress,
                                                 write_table)
from ehpf_ros.evaluation.changing_worlds import change_kind_of, changing_suite
from ehpf_ros.evaluation.experiment import ExperimentConfig, MODES, RESULTS_FILE, run_experiment
from ehpf_ros.evaluation.recording import EndReason
from ehpf_ros.evaluation.results_schema import validate_results
from ehpf_ros.evaluation.run_figures import explore_budget
from ehpf_ros.evaluation.worldgen import (ALL_KINDS, BACKSLIDE_FAMILIES, backslide_suite, kind_of,
                                          write_world)
from ehpf_ros.learning.memory import write_atomically
from ehpf_ros.world.model import load_world, WorldError

# Valid Fast DDS domains that tests, benches and experiments by hand leave free (they use 1..80
# and 150..199): one per worker, so that no two runs on a machine share discovery traffic.
DOMAIN_IDS = range(81, 102)
MAX_ATTEMPT_SIM_S = 400.0  # [s] simulated time an attempt may take, as in the suite bench
MAX_ATTEMPT_WALL_S = 300.0  # [s] wall time an attempt may take (a stalled machine)
MIX = 'mix'  # --generate mix:N draws the backslide suite, its families in turn
CHANGING = 'changing'  # --generate changing:N draws the changing suite, its kinds in turn
RUNS_DIR, WORLDS_DIR = 'runs', 'worlds'
ERROR_FILE = 'error.txt'  # in a run's folder: why it failed without results
TABLE_FILE, FIGURE_FILE = 'campaign.csv', 'campaign.png'
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
DASK_VERSION = '2026.11.0'  # the one requirements.txt pins


class RunState(Enum):
    """Where a run stands: results that count, a failure, or not run (to the end) yet."""

    DONE = 'done'
    FAILED = 'failed'
    PENDING = 'pending'


@dataclass(frozen=True)
class Task:
    """One run of a campaign: a world file in a mode with a seed, and where it writes."""

    index: int  # its place in the campaign: rows and figures follow this order
    world: str  # the world's name
    family: str
    world_file: str
    mode: str
    seed: int
    attempts: int
    out_dir: str
    max_attempt_sim_s: float = MAX_ATTEMPT_SIM_S
    max_attempt_wall_s: float = MAX_ATTEMPT_WALL_S


@dataclass
class Campaign:
    """What a campaign pass did: runs in all, skipped, run now, failed, rows and files."""

    total: int
    skipped: int  # done or failed before, not run again
    ran: int
    failed: int  # of all runs, after this pass
    rows: list[dict]
    files: dict
    outcomes: list[dict]  # of the runs run in this pass, as they finished


def run_folder(out: Path, world: str, mode: str, seed: int) -> Path:
    """Return the results folder of one run."""
    return Path(out) / RUNS_DIR / f'{world}__{mode}__s{seed}'


def read_results(task: Task) -> dict | None:
    """Return the run's results when its results.json is valid and its own, else None."""
    try:
        results = json.loads((Path(task.out_dir) / RESULTS_FILE).read_text())
    except (OSError, ValueError):
        return None
    if validate_results(results):
        return None
    if (results.get('world'), results.get('seed'), results.get('mode'),
            results.get('attempts_planned')) != (task.world, task.seed, task.mode, task.attempts):
        return None
    return results


def run_state(task: Task) -> tuple[RunState, str]:
    """Return the state of a run from its folder, and why it failed."""
    results = read_results(task)
    if results is not None:
        cut = [a['end'] for a in results['attempts']
               if str(a.get('end', '')).startswith(EndReason.WALL_TIMEOUT)]
        return (RunState.FAILED, f'attempt {len(results["attempts"])}: {cut[0]}') if cut \
            else (RunState.DONE, '')
    error = Path(task.out_dir) / ERROR_FILE
    if error.exists():
        return RunState.FAILED, error.read_text().strip()
    return RunState.PENDING, ''


def record_error(task: Task, message: str):
    """Write why a run failed into its folder."""
    write_atomically(Path(task.out_dir) / ERROR_FILE, message + '\n')


@contextmanager
def dds_domain(domain: int):
    """Run the body on a DDS domain, discovering on this machine only; restore the env after."""
    names = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')
    before = {name: os.environ.get(name) for name in names}
    os.environ.update({'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def worker_domain(domain_ids) -> int:
    """
    Return the DDS domain of this Dask worker, the first of ``domain_ids`` outside Dask.

    A local cluster names its workers 0, 1, ...: each takes its own domain. Workers of another
    cluster are told apart by their address (they share a domain only on a hash collision, and
    the experiment's namespaces keep even those apart).
    """
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError):
        return domain_ids[0]
    name = worker.name
    number = name if isinstance(name, int) else zlib.crc32(str(worker.address).encode())
    return domain_ids[number % len(domain_ids)]


def run_task(task: Task, domain_ids=DOMAIN_IDS) -> dict:
    """Run one task here, on this worker's DDS domain; return its key, state and message."""
    out = Path(task.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in (ERROR_FILE, RESULTS_FILE):
        (out / stale).unlink(missing_ok=True)
    started = time.monotonic()
    domain = worker_domain(domain_ids)
    with dds_domain(domain):
        try:
            run_experiment(ExperimentConfig(
                world=task.world_file, attempts=task.attempts, out_dir=out, seed=task.seed,
                mode=task.mode, quiet=True, max_attempt_sim_s=task.max_attempt_sim_s,
                max_attempt_wall_s=task.max_attempt_wall_s))
        except Exception as error:  # one broken run must not end a campaign of hundreds
            record_error(task, f'{type(error).__name__}: {error}')
    state, message = run_state(task)
    if state is RunState.PENDING:
        record_error(task, 'the run left no valid results.json')
        state, message = run_state(task)
    return {'index': task.index, 'state': state.value, 'message': message, 'domain': domain,
            'wall_s': time.monotonic() - started}


def run_here(domain_ids=DOMAIN_IDS):
    """Return a runner that runs the tasks one by one in this process (the sequential path)."""
    @contextmanager
    def runner():
        yield lambda tasks: ((task, run_task(task, domain_ids)) for task in tasks)
    return runner


def local_cluster_settings() -> dict:
    """
    Return the Dask settings of the local cluster: spawned workers that run a run as fast as alone.

    Dask's nanny starts its workers with glibc's ``MALLOC_TRIM_THRESHOLD_`` at 64 KiB, so that
    every free of a scan's grid arrays gives the memory back and the next scan faults it in
    again: two runs side by side each took about 1.13 times as long with it as without it. The
    workers' statistical profiler walks the run's Python stack every 10 ms while holding the GIL.
    Both go; Dask's other worker variables (one thread for OpenMP and BLAS) stay.
    """
    import dask
    environ = dict(dask.config.get('distributed.nanny.pre-spawn-environ'))
    environ.pop('MALLOC_TRIM_THRESHOLD_', None)
    return {'distributed.worker.multiprocessing-method': 'spawn',
            'distributed.scheduler.worker-saturation': 1.0,
            'distributed.nanny.pre-spawn-environ': environ,
            'distributed.worker.profile.enabled': False}


def run_on_dask(scheduler: str | None = None, workers: int | None = None,
                domain_ids=DOMAIN_IDS):
    """
    Return a runner on Dask: the cluster at ``scheduler``, else a local one of ``workers``.

    The local cluster's workers are spawned processes (rclpy and DDS do not survive a fork) of
    one thread each, without a memory limit (a run's memory is bounded by its attempts), in
    :func:`local_cluster_settings`. Workers of another cluster run what their own settings say.
    """
    @contextmanager
    def runner():
        import dask
        from distributed import Client, LocalCluster
        if scheduler:
            with Client(scheduler) as client:
                yield lambda tasks: _completed(client, tasks, domain_ids)
            return
        with dask.config.set(local_cluster_settings()), LocalCluster(
                n_workers=workers or os.cpu_count(), threads_per_worker=1, processes=True,
                dashboard_address=None, memory_limit=0) as cluster, Client(cluster) as client:
            yield lambda tasks: _completed(client, tasks, domain_ids)
    return runner


def _completed(client, tasks: list[Task], domain_ids):
    """Yield (task, outcome) of every task as the cluster finishes it, in campaign order."""
    from distributed import as_completed
    futures = {client.submit(run_task, task, domain_ids, pure=False, priority=-task.index): task
               for task in tasks}
    for future in as_completed(futures):
        task = futures.pop(future)
        try:
            outcome = future.result()
        except Exception as error:  # the worker died (KilledWorker), or the task never ran
            record_error(task, f'{type(error).__name__}: {error}')
            outcome = {'index': task.index, 'state': RunState.FAILED.value,
                       'message': str(error), 'domain': None, 'wall_s': float('nan')}
        yield task, outcome


def run_campaign(tasks: list[Task], out: Path, runner, retry_failed: bool = False,
                 stream=sys.stderr) -> Campaign:
    """
    Run the tasks not done yet (and the failed ones on request), then write table and figure.

    ``runner`` is :func:`run_here` or :func:`run_on_dask`'s; it is entered only when there is
    something to run. Interrupted (KeyboardInterrupt), it writes nothing more: a rerun resumes.
    """
    out = Path(out)
    states = {task.index: run_state(task)[0] for task in tasks}
    todo = [t for t in tasks if states[t.index] is RunState.PENDING
            or (retry_failed and states[t.index] is RunState.FAILED)]
    kept_failures = sum(s is RunState.FAILED for s in states.values()) - sum(
        states[t.index] is RunState.FAILED for t in todo)
    progress = Progress(len(tasks), len(tasks) - len(todo), kept_failures, stream)
    outcomes = []
    if todo:
        with runner() as execute:
            for _, outcome in execute(todo):
                outcomes.append(outcome)
                progress.update(outcome['state'] == RunState.FAILED.value)
    progress.close()
    budget, _ = explore_budget()
    rows = []
    for task in tasks:
        state, message = run_state(task)
        rows += attempt_rows(task, read_results(task), state.value, message, budget)
    files = {'table': write_table(rows, out / TABLE_FILE),
             'figure': draw_campaign(rows, out / FIGURE_FILE)}
    failed = sum(run_state(t)[0] is RunState.FAILED for t in tasks)
    return Campaign(len(tasks), len(tasks) - len(todo), len(todo), failed, rows, files,
                    outcomes)


# --- what to run --------------------------------------------------------------------------------

@dataclass(frozen=True)
class WorldInput:
    """A world of the campaign: its name, family and world file."""

    name: str
    family: str
    path: str


def generated_worlds(spec: str, world_seed: int, out: Path) -> list[WorldInput]:
    """
    Return the worlds of ``FAMILY:COUNT``, written to ``out``/worlds.

    A family draws COUNT worlds of it over the backslide suite's sensors and robot radii; ``mix``
    draws the backslide suite itself, ``changing`` the changing suite (its families are the
    change kinds). Raises ValueError for a spec that is none of these.
    """
    family, _, count = spec.partition(':')
    if family not in ALL_KINDS + (MIX, CHANGING) or not count.isdigit() or int(count) < 1:
        raise ValueError(f'--generate takes FAMILY:COUNT with COUNT >= 1 and FAMILY one of '
                         f'{", ".join(ALL_KINDS + (MIX, CHANGING))}; got {spec!r}')
    if family == CHANGING:
        worlds = changing_suite(int(count), world_seed)
    else:
        families = BACKSLIDE_FAMILIES if family == MIX else (family,)
        worlds = backslide_suite(int(count), world_seed, families)
    return [WorldInput(world.name, family_of(world.name),
                       str(write_world(world, Path(out) / WORLDS_DIR / f'{world.name}.yaml')))
            for world in worlds]


def family_of(world_name: str) -> str:
    """Return the family of a generated world: its worldgen kind, or its change's kind."""
    try:
        return kind_of(world_name)
    except ValueError:
        return change_kind_of(world_name)


def file_world(path: str | Path) -> WorldInput:
    """
    Return a world file as a campaign world; raises WorldError when it does not load.

    Its family is the worldgen family its name tells, else the name of its folder.
    """
    world = load_world(str(path))
    try:
        family = family_of(world.name)
    except ValueError:
        family = Path(path).resolve().parent.name
    return WorldInput(world.name, family, str(Path(path).resolve()))


def folder_worlds(folder: str | Path) -> list[WorldInput]:
    """Return the world files (*.yaml) of a folder, by name; raises WorldError if none."""
    paths = sorted(Path(folder).glob('*.yaml'))
    if not paths:
        raise WorldError(f'no world files (*.yaml) in {folder}')
    return [file_world(path) for path in paths]


def build_tasks(worlds: list[WorldInput], modes, seeds, attempts: int, out: Path,
                max_attempt_sim_s: float = MAX_ATTEMPT_SIM_S,
                max_attempt_wall_s: float = MAX_ATTEMPT_WALL_S) -> list[Task]:
    """Return a task per world, mode and seed, in that order; raises ValueError on a name twice."""
    names = [w.name for w in worlds]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f'two worlds are named {", ".join(twice)}: a run folder is named after '
                         'its world, so names must differ')
    combos = [(w, m, s) for w in worlds for m in modes for s in seeds]
    return [Task(i, w.name, w.family, w.path, m, s, attempts, str(run_folder(out, w.name, m, s)),
                 max_attempt_sim_s, max_attempt_wall_s) for i, (w, m, s) in enumerate(combos)]


def _integers(text: str) -> list[int]:
    """Return the comma-separated non-negative integers of a command-line value."""
    values = [v.strip() for v in text.split(',') if v.strip()]
    if not values or not all(v.isdigit() for v in values):
        raise argparse.ArgumentTypeError(f'expected comma-separated integers >= 0, got {text!r}')
    return [int(v) for v in values]


def parse_arguments(argv: list[str]) -> tuple[argparse.Namespace, list[Task]]:
    """Return the options of a command line and the campaign's tasks (worlds are written)."""
    parser = argparse.ArgumentParser(prog='campaign', description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', required=True, type=Path, help='campaign folder')
    parser.add_argument('--generate', action='append', default=[], metavar='FAMILY:COUNT',
                        help=f'worldgen worlds: a family of {", ".join(ALL_KINDS)}, {MIX} '
                        f'for the backslide suite, or {CHANGING} for the changing suite '
                        '(repeatable)')
    parser.add_argument('--world-seed', type=int, default=0, help='seed of the worldgen draws')
    parser.add_argument('--world-dir', action='append', default=[], metavar='DIR',
                        help='a folder of world files (repeatable)')
    parser.add_argument('--world', action='append', default=[], metavar='FILE',
                        help='a world file, e.g. one made from a map (repeatable)')
    parser.add_argument('--seeds', type=_integers, default=[0],
                        help='comma-separated experiment seeds (default 0)')
    parser.add_argument('--modes', default=','.join(MODES),
                        help=f'comma-separated modes (default {",".join(MODES)})')
    parser.add_argument('--attempts', type=int, default=3, help='attempts per run (default 3)')
    parser.add_argument('--workers', type=int, default=None,
                        help='processes of the local cluster (default: one per core)')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='run on the Dask cluster of this scheduler, e.g. tcp://HOST:8786')
    parser.add_argument('--retry-failed', action='store_true', help='rerun the failed runs')
    parser.add_argument('--max-attempt-sim-s', type=float, default=MAX_ATTEMPT_SIM_S,
                        help=f'simulated-time bound of an attempt (default {MAX_ATTEMPT_SIM_S:g})')
    parser.add_argument('--max-attempt-wall-s', type=float, default=MAX_ATTEMPT_WALL_S,
                        help=f'wall-time bound of an attempt (default {MAX_ATTEMPT_WALL_S:g})')
    args = parser.parse_args(argv)
    if importlib.util.find_spec('distributed') is None:
        parser.error(f'campaign needs Dask: pip install "dask[distributed]=={DASK_VERSION}"')
    args.modes = tuple(m for m in args.modes.split(',') if m)
    if not args.modes or set(args.modes) - set(MODES):
        parser.error(f'--modes takes some of {",".join(MODES)}, got {",".join(args.modes)}')
    if args.attempts < 1:
        parser.error('--attempts must be at least 1')
    if args.workers is not None and (args.workers < 1 or args.scheduler):
        parser.error('--workers must be at least 1, and is for the local cluster only '
                     '(not with --scheduler)')
    if not (args.max_attempt_sim_s > 0 and args.max_attempt_wall_s > 0):
        parser.error('the bounds must be positive')
    if not (args.generate or args.world_dir or args.world):
        parser.error('no worlds: give --generate, --world-dir or --world')
    try:
        worlds = [w for spec in args.generate
                  for w in generated_worlds(spec, args.world_seed, args.out)]
        worlds += [w for folder in args.world_dir for w in folder_worlds(folder)]
        worlds += [file_world(path) for path in args.world]
        tasks = build_tasks(worlds, args.modes, args.seeds, args.attempts, args.out,
                            args.max_attempt_sim_s, args.max_attempt_wall_s)
    except (ValueError, WorldError) as error:
        parser.error(str(error))
    return args, tasks


def _interrupt(signum, frame):
    """Raise KeyboardInterrupt: a campaign ends on SIGTERM as on Ctrl-C."""
    raise KeyboardInterrupt


def main(argv=None) -> int:
    """Run the campaign command; return 0 iff no run failed."""
    args, tasks = parse_arguments(sys.argv[1:] if argv is None else list(argv))
    where = args.scheduler or f'a local cluster of {args.workers or os.cpu_count()} workers'
    print(f'campaign: {len(tasks)} runs ({len(tasks) // len(args.modes) // len(args.seeds)} '
          f'worlds x {len(args.modes)} modes x {len(args.seeds)} seeds, {args.attempts} '
          f'attempts) on {where}', file=sys.stderr, flush=True)
    started = time.monotonic()
    # SIGTERM (a batch system, kill) ends a campaign as Ctrl-C does: the cluster is closed.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        campaign = run_campaign(tasks, args.out, run_on_dask(args.scheduler, args.workers),
                                args.retry_failed)
    except KeyboardInterrupt:
        done = sum(run_state(t)[0] is not RunState.PENDING for t in tasks)
        print(f'\ncampaign: interrupted with {done} of {len(tasks)} runs finished; the same '
              'command resumes', file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f'campaign: {campaign.ran} runs in {time.monotonic() - started:.0f} s, '
          f'{campaign.skipped} skipped, {campaign.failed} failed of {campaign.total}; table '
          f'{campaign.files["table"]}, figure {campaign.files["figure"]}')
    return EXIT_FAILED if campaign.failed else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
