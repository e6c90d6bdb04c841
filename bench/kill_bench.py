"""
kill -9 of each node in the middle of an attempt, restarted by a supervisor: what survives.

The simulator, the planner and the optimiser run as separate processes (``python -m
ehpf_ros.nodes.<node>``, as the console scripts run them) with the experiment's settings
(lockstep, planner and optimiser on the ground truth in ``map``), on a DDS domain and namespace
of their own; this process records what they publish (the experiment's recorder) and
supervises. When the chosen attempt has run the chosen simulated seconds, the chosen node gets
SIGKILL; the supervisor checks that the memory file on disk loads (a copy, with
:func:`ehpf_ros.learning.memory.load_memory`), waits DOWN_S and until it has heard everything
that was sent (:func:`drain`), and starts the node again:

* the optimiser with the same parameters (it loads its memory file);
* the planner with ``first_attempt`` the attempt in progress, which goes on from where the robot
  stands (as an attempt without a route: the known way, once an attempt has reached the goal);
* the simulator from where the world was: the robot's true pose and the simulated time of the
  last ground truth heard (``start_pose``, ``start_time_s``),
  as a robot's driver that restarts finds its robot where it stopped, and its clock on.

A run completes when every attempt has ended at the goal, within a wall bound; then the
optimiser has MEMORY_WAIT_S to record the last attempt in its file. It prints one
line per run: node, attempt and instant of the kill, per attempt goal yes/NO and the true length
driven, contacts, whether the memory loaded at the kill and at the end, its finished attempts,
and what the kill lost::

    .venv/bin/python bench/kill_bench.py [--nodes simulator,planner,optimiser]
        [--instants 1:5,2:5,3:5] [--world two_walls] [--attempts 3] [--down-until-end]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import random
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from ehpf_ros.evaluation.experiment import (GROUND_TRUTH_TOPIC, MAP_FRAME, ODOM_RATE_HZ,
                                            REAL_TIME_FACTOR, SCAN_RATE_HZ)
from ehpf_ros.evaluation.recording import attempt_of_stamps, DECIMALS
from ehpf_ros.learning.memory import load_memory
from ehpf_ros.nodes.planner_parameters import SETTINGS as PLANNER_SETTINGS
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import load_world

NODES = ('simulator', 'planner', 'optimiser')
DOWN_S = 1.0  # [s] wall time a killed node stays down
KILL_LOCKSTEP_TIMEOUT_S = 10.0  # [s] a scan nobody answers holds time this long: the planner
#                               down costs that once, and between attempts it outlasts evolution
RUN_WALL_S = 600.0  # [s] wall bound of one run
SPIN_STEP_S = 0.05  # [s]
# [m] farther than the robot drives between two ground truth poses (0.5 m/s at 10 Hz, twice)
MAX_STEP_M = 0.1
# [m/s] twice the planner's top speed: a step between poses further apart in time than one
# ground truth period is a jump only beyond this speed
MAX_SPEED_MPS = 2.0 * PLANNER_SETTINGS['max_linear_speed_mps'].default
QUIET_S = 1.0  # [s] wall time without ground truth after which the killed node has said all
DRAIN_BOUND_S = 60.0  # [s]
MEMORY_WAIT_S = 60.0  # [s] wall time the optimiser may take, after the last end, to record it
DISCOVERY_WAIT_S = 60.0  # [s] wall time the supervisor may take to discover the simulator
DOMAIN_IDS = range(150, 200)  # DDS domains of these runs


@dataclass
class KillRun:
    """What one run with one kill showed."""

    node: str
    attempt: int  # the attempt the kill came in
    attempts: int  # planned in all
    after_s: float  # simulated seconds into that attempt
    ends: list = field(default_factory=list)  # (attempt, state, stamp [s]) of every attempt end
    lengths_m: list = field(default_factory=list)  # true length driven per attempt
    jumps: list = field(default_factory=list)  # per attempt, true steps beyond MAX_STEP_M
    collisions: int = 0
    killed: bool = False
    memory_at_kill: str = ''  # what load_memory said of the file at the kill
    memory_at_kill_ok: bool = False
    memory_at_end_ok: bool = False
    memory_attempts: int = -1  # finished attempts in the memory file at the end
    memory_age_s: float = math.nan  # [s] wall age of the memory file at the kill
    message: str = ''
    wall_s: float = 0.0

    @property
    def completed(self) -> bool:
        """Whether every planned attempt ended at the goal."""
        return len(self.ends) == self.attempts and all(
            s is PlannerState.GOAL_REACHED for _, s, _ in self.ends)


def node_command(node: str, namespace: str, parameters: dict, remap_odom: bool) -> list[str]:
    """Return the command line that runs one node as its console script does."""
    # Info: each node's log file says what it did, for a run that goes wrong.
    command = [sys.executable, '-m', f'ehpf_ros.nodes.{node}', '--ros-args', '-r',
               f'__ns:={namespace}', '-r', f'/clock:={namespace}/clock', '--log-level', 'info']
    if remap_odom:
        command += ['-r', f'odom:={GROUND_TRUTH_TOPIC}']
    for name, value in parameters.items():
        text = ('true' if value else 'false') if isinstance(value, bool) else str(value)
        command += ['-p', f'{name}:={text}']
    return command


def check_memory(path: Path, world: str, mode: str) -> tuple[bool, str, int]:
    """Load a copy of the memory file (a bad one is moved aside); return ok, message, attempts."""
    if not path.exists():
        return True, 'no memory file yet', 0
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / path.name
        shutil.copy2(path, copy)
        loaded = load_memory(copy, world, mode)
    if loaded.memory is None:
        return False, loaded.message, -1
    return True, loaded.message, len(loaded.memory.attempts)


class System:
    """The three node processes of one run, and the parameters to start each again."""

    def __init__(self, world: str, attempts: int, folder: Path, seed: int, mode: str):
        self.namespace = f'/kill_{os.getpid()}_{secrets.token_hex(3)}'
        self.memory_file = folder / 'optimiser_memory.json'
        self.log_folder = folder
        self.parameters = {
            'optimiser': {'world': world, 'mode': mode, 'seed': seed, 'lockstep': True,
                          'use_sim_time': True, 'memory_file': str(self.memory_file),
                          'odom_frame': MAP_FRAME},
            'planner': {'world': world, 'attempts': attempts, 'lockstep': True, 'mode': mode,
                        'seed': seed, 'use_sim_time': True, 'odom_frame': MAP_FRAME},
            'simulator': {'world': world, 'lockstep': True, 'seed': seed,
                          'real_time_factor': REAL_TIME_FACTOR,
                          'lockstep_timeout_s': KILL_LOCKSTEP_TIMEOUT_S,
                          'scan_rate_hz': SCAN_RATE_HZ, 'odom_rate_hz': ODOM_RATE_HZ}}
        self.processes: dict[str, subprocess.Popen] = {}
        self.starts = {name: 0 for name in NODES}

    def start(self, node: str, **changes):
        """Start a node with its parameters and ``changes``; its output goes to a log file."""
        parameters = {**self.parameters[node], **changes}
        self.starts[node] += 1
        log = open(self.log_folder / f'{node}_{self.starts[node]}.log', 'w')
        self.processes[node] = subprocess.Popen(
            node_command(node, self.namespace, parameters, node != 'simulator'),
            stdout=log, stderr=subprocess.STDOUT)
        log.close()

    def kill(self, node: str):
        """SIGKILL a node and reap it."""
        process = self.processes[node]
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)

    def stop(self):
        """Interrupt every node (they save and shut down), kill what hangs."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes.values():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def run_with_kill(node: str, attempt: int, after_s: float, world: str = 'two_walls',
                  attempts: int = 3, seed: int = 0, mode: str = 'explore',
                  folder: Path | None = None, wall_bound_s: float = RUN_WALL_S,
                  down_until_end: bool = False) -> KillRun:
    """
    Run ``attempts`` attempts, kill ``node`` ``after_s`` simulated seconds into ``attempt``.

    With ``down_until_end`` a killed optimiser starts again only once that attempt has ended:
    down at its end, as a node whose restart is slow (the planner and the simulator cannot be:
    the attempt ends only with them). The caller chooses the DDS domain (ROS_DOMAIN_ID) and
    keeps discovery local.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from ehpf_ros.nodes.recorder import Recorder

    started = time.monotonic()
    folder = Path(folder or tempfile.mkdtemp(prefix='ehpf_kill_'))
    folder.mkdir(parents=True, exist_ok=True)
    world_name = load_world(world).name
    run = KillRun(node, attempt, attempts, after_s)
    system = System(world, attempts, folder, seed, mode)
    context = Context()
    rclpy.init(args=['kill_bench', '--ros-args', '--log-level', 'warn'], context=context)
    executor = SingleThreadedExecutor(context=context)
    recorder = Recorder(context=context, namespace=system.namespace)
    executor.add_node(recorder)
    seen = 0
    collisions_before = 0  # contacts counted by simulators killed before
    pending_restart = False  # the killed node waits for the attempt's end (down_until_end)
    try:
        for name in ('optimiser', 'simulator'):
            system.start(name)
        # The planner last, once this process has discovered the simulator's ground truth: a
        # lockstep simulator holds time until the planner answers, so nothing it sends is lost
        # to a supervisor still discovering it (under load that took long enough in CI to miss
        # 10 m of attempt 1).
        discovery_deadline = time.monotonic() + DISCOVERY_WAIT_S
        while (recorder.count_publishers(GROUND_TRUTH_TOPIC) == 0
               and time.monotonic() < discovery_deadline):
            executor.spin_once(timeout_sec=SPIN_STEP_S)
        system.start('planner')
        deadline = started + wall_bound_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=SPIN_STEP_S)
            statuses = recorder.recording.statuses
            finished = False
            while seen < len(statuses):
                status, _ = statuses[seen]
                seen += 1
                number = status.attempt
                if status.state.ends_attempt and number == len(run.ends) + 1:
                    run.ends.append((number, status.state, status.stamp_s))
                finished |= status.state is PlannerState.FINISHED
            if pending_restart and len(run.ends) >= attempt:
                pending_restart = False
                system.start(node)
            if finished or len(run.ends) >= attempts or (
                    run.ends and run.ends[-1][1] is PlannerState.UNREACHABLE):
                break
            since = run.ends[-1][2] if run.ends else 0.0
            if (not run.killed and len(run.ends) + 1 == attempt
                    and recorder.last_odom_s - since >= after_s):
                run.killed = True
                age = time.time() - system.memory_file.stat().st_mtime \
                    if system.memory_file.exists() else math.nan
                system.kill(node)
                run.memory_age_s = age
                run.memory_at_kill_ok, run.memory_at_kill, _ = check_memory(
                    system.memory_file, world_name, mode)
                # Only a dead simulator falls silent; the others are down for DOWN_S.
                drain(executor, recorder.recording.odom if node == 'simulator' else [],
                      DOWN_S)
                if down_until_end and node == 'optimiser':
                    pending_restart = True
                    continue
                if node == 'planner':
                    system.start('planner', first_attempt=len(run.ends) + 1)
                elif node == 'simulator':
                    collisions_before += (recorder.recording.collisions or [0])[-1]
                    x, y, yaw = (recorder.recording.odom[-1][1:] if recorder.recording.odom
                                 else load_world(world).start)
                    system.start('simulator', start_pose=f'{x!r} {y!r} {yaw!r}',
                                 start_time_s=max(0.0, recorder.last_odom_s) + 1.0 / SCAN_RATE_HZ)
                else:
                    system.start(node)
        else:
            run.message = f'not done within {wall_bound_s:g} s wall time'
        # The optimiser records the last attempt once its path has come: give it the time.
        deadline = time.monotonic() + MEMORY_WAIT_S
        while (time.monotonic() < deadline
               and check_memory(system.memory_file, world_name, mode)[2] < len(run.ends)):
            executor.spin_once(timeout_sec=SPIN_STEP_S)
    finally:
        system.stop()
        executor.shutdown()
        recorder.destroy_node()
        rclpy.try_shutdown(context=context)
    run.memory_at_end_ok, message, run.memory_attempts = check_memory(system.memory_file,
                                                                      world_name, mode)
    if not run.memory_at_end_ok:
        run.message += f' memory at the end: {message}'
    run.lengths_m, run.jumps = attempt_lengths(recorder.recording.odom,
                                               [e[2] for e in run.ends])
    run.collisions = collisions_before + (recorder.recording.collisions or [0])[-1]
    run.wall_s = time.monotonic() - started
    return run


def drain(executor, heard: list, least_s: float):
    """
    Spin for ``least_s``, and on until nothing has been added to ``heard`` for QUIET_S.

    Under load this process takes the ground truth well behind the nodes: the simulator must
    restart from the last pose and time it published, not from one the recorder had reached
    (a restart from behind sends the robot back and time backwards).
    """
    started = time.monotonic()
    count, quiet_since = len(heard), started  # an empty list: quiet from the start
    while time.monotonic() - started < DRAIN_BOUND_S:
        executor.spin_once(timeout_sec=SPIN_STEP_S)
        now = time.monotonic()
        if len(heard) != count:
            count, quiet_since = len(heard), now
        if now - started >= least_s and now - quiet_since >= QUIET_S:
            return


def attempt_lengths(odom: list, end_stamps: list[float]) -> tuple[list[float], list[int]]:
    """
    Return the true length [m] driven in each attempt, and its jumps, from the ground truth.

    A step longer than MAX_STEP_M between two poses, and faster than MAX_SPEED_MPS, is a reset
    (to the start), not a drive: while a planner waits for its route longer than the lockstep
    timeout here, time goes on and the reset falls inside the next attempt's stamps. A longer
    step over a longer time is a gap in what was heard, driven: a restarted simulator goes on
    before this process has discovered its new publishers, and what it sends until then is
    not heard.
    """
    records = np.array(odom, dtype=float).reshape(-1, 4)
    records = records[np.argsort(records[:, 0], kind='stable')]
    attempt_of = attempt_of_stamps(records[:, 0], end_stamps)
    lengths, jumps = [], []
    for attempt in range(1, len(end_stamps) + 1):
        mine = records[attempt_of == attempt]
        steps = np.linalg.norm(np.diff(np.round(mine[:, 1:3], DECIMALS), axis=0), axis=1)
        jumped = steps > np.maximum(MAX_STEP_M, MAX_SPEED_MPS * np.diff(mine[:, 0]))
        lengths.append(float(steps[~jumped].sum()))
        jumps.append(int(jumped.sum()))
    return lengths, jumps


def run_line(run: KillRun) -> str:
    """Return the line printed for one run."""
    cells = ' '.join(f"{k}: {'yes' if s is PlannerState.GOAL_REACHED else 'NO':>3} "
                     f'{length:5.2f} m' + (f' ({jumps} jumps)' if jumps else '')
                     for (k, s, _), length, jumps in zip(run.ends, run.lengths_m, run.jumps))
    return (f'kill {run.node:<9} attempt {run.attempt} at {run.after_s:4.1f} s: {cells}  '
            f"coll {run.collisions}  memory at kill {'ok' if run.memory_at_kill_ok else 'BAD'} "
            f'({run.memory_age_s:.1f} s old), at end '
            f"{'ok' if run.memory_at_end_ok else 'BAD'} ({run.memory_attempts} attempts)  "
            f"{'completed' if run.completed else 'NOT COMPLETED'}  wall {run.wall_s:.0f} s"
            + (f'  {run.message}' if run.message else ''))


def parse_arguments(argv):
    """Return the command line's options, checked."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--nodes', default=','.join(NODES), help='nodes to kill, in turn')
    parser.add_argument('--instants', default='1:5,1:20,2:5,3:5',
                        help='attempt:simulated seconds into it of each kill (default '
                        '1:5,1:20,2:5,3:5)')
    parser.add_argument('--world', default='two_walls')
    parser.add_argument('--attempts', type=int, default=3)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--down-until-end', action='store_true',
                        help='start a killed optimiser again only once its attempt has ended')
    args = parser.parse_args(argv)
    args.nodes = [n for n in args.nodes.split(',') if n]
    if set(args.nodes) - set(NODES):
        parser.error(f'--nodes takes some of {",".join(NODES)}')
    args.instants = [(int(a), float(s)) for a, s in
                     (item.split(':') for item in args.instants.split(',') if item)]
    if any(not 1 <= a <= args.attempts for a, _ in args.instants):
        parser.error('every instant\'s attempt must lie in 1 .. --attempts')
    return args


def main(argv=None) -> int:
    """Run every node x instant and print a line each; return 1 if one did not survive."""
    args = parse_arguments(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().choice(DOMAIN_IDS)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    failed = 0
    for node in args.nodes:
        for attempt, after_s in args.instants:
            run = run_with_kill(node, attempt, after_s, args.world, args.attempts, args.seed,
                                down_until_end=args.down_until_end)
            print(run_line(run), flush=True)
            failed += not (run.completed and run.killed and run.memory_at_kill_ok
                           and run.memory_at_end_ok and run.memory_attempts == len(run.ends))
    print(f'kill_bench: {failed} runs of {len(args.nodes) * len(args.instants)} did not '
          'survive')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
