"""
The ``experiment`` command: the paper's experiment through the real nodes, then its report.

``experiment --world NAME_OR_PATH --attempts N --out DIR [--seed S] [--mode explore|conservative]
[--max-attempt-sim-s T] [--max-attempt-wall-s W] [--bag] [--quiet]``

One process, one private rclpy Context, one executor (:func:`run_executor`): the simulator
(lockstep, so that the run is a pure function of the seeds and not of the machine's load), the
planner, the optimiser (its memory file in DIR, removed at the start so that every run starts
from scratch) and the recorder, all in a namespace of their own (``/clock`` too is remapped into
it). It spins until every attempt has ended, an attempt ends unreachable, or an attempt exceeds
its simulated or wall-time bound; then it adds the global harmonic field path and the shortest
path for the disk, writes DIR/results.json and DIR/report.png, prints the table and exits 0 if
and only if every attempt reached the goal. With ``--bag`` a bag recorder node
(nodes/bag_recorder.py) writes the run's topics into the MCAP rosbag2 folder DIR/bag.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import importlib.util
import json
import os
from pathlib import Path
import secrets
import sys
import time

import numpy as np

from ehpf_ros.evaluation.recording import (assemble_results, AttemptEnd, AttemptOutcome, EndReason,
                                           failure_message)
from ehpf_ros.evaluation.report import draw_report, format_table
from ehpf_ros.evaluation.results_schema import validate_results
from ehpf_ros.learning.memory import write_atomically
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import load_world, World, WorldError

MODES = ('explore', 'conservative')
MEMORY_FILE = 'optimiser_memory.json'  # in the output folder
RESULTS_FILE = 'results.json'
REPORT_FILE = 'report.png'
ANIMATION_FILE = 'attempt_{}.gif'  # with --animate, one per attempt (1-based)
BAG_DIR = 'bag'  # the rosbag2 folder (metadata.yaml and an .mcap file), with --bag
BAG_FILES = ('metadata.yaml', '*.mcap')  # what a previous run's bag folder may hold
DEFAULT_MAX_ATTEMPT_SIM_S = 400.0  # [s] simulated time an attempt may take
DEFAULT_MAX_ATTEMPT_WALL_S = 300.0  # [s] wall time an attempt may take (a stalled system)
REAL_TIME_FACTOR = 1000.0  # the simulator's cap; lockstep makes the planner the pace
# One odom per scan: 20 poses per metre at the 0.5 m/s top speed (results.json wants 10), and
# the recorder pairs each collision count with the odom of its instant.
SCAN_RATE_HZ = 10.0  # [Hz]
ODOM_RATE_HZ = SCAN_RATE_HZ  # [Hz]
LOCKSTEP_TIMEOUT_S = 60.0  # [s] wall time a scan waits for its answer (evolution included)
SPIN_STEP_S = 0.05  # [s] longest wait of one executor turn
DRAIN_S = 0.3  # [s] wall time spun after the end, for the messages stamped with it
BAG_CATCH_UP_S = 5.0  # [s] wall time the bag may take after that to write the last scans
BAG_QUIET_S = 0.2  # [s] wall time without a message after which the bag has them all
PROGRESS_EVERY_S = 2.0  # [s] wall time between progress lines
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
GROUND_TRUTH_TOPIC = 'ground_truth/odom'  # the simulator's true pose, in MAP_FRAME
MAP_FRAME = 'map'


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run: the world, how many attempts, where to write, seed, mode and bounds."""

    world: str
    attempts: int
    out_dir: Path
    seed: int = 0
    mode: str = 'explore'
    max_attempt_sim_s: float = DEFAULT_MAX_ATTEMPT_SIM_S
    max_attempt_wall_s: float = DEFAULT_MAX_ATTEMPT_WALL_S
    quiet: bool = False
    ros_args: tuple[str, ...] = ()  # a command line; rcl takes its --ros-args sections
    # Simulator parameters set on top of the experiment's own (e.g. dropout_probability), so
    # that a run can show what the nodes make of a noisier sensor; lockstep stays on.
    simulator_overrides: dict = field(default_factory=dict)
    # Where planner and optimiser take the robot's pose in the world file's frame: the ground
    # truth, or the simulator's estimated/odom, which carries its odometry noise and drift.
    pose_topic: str = GROUND_TRUTH_TOPIC
    bag: bool = False  # record the run's topics into out_dir / BAG_DIR
    animate: bool = False  # write out_dir / attempt_<k>.gif for every attempt


@dataclass
class ExperimentRun:
    """The outcome of a run: its results dict, the attempts' ends, the message, wall time."""

    results: dict
    outcomes: list[AttemptOutcome]
    message: str  # empty when every attempt reached the goal
    wall_time_s: float
    files: dict = field(default_factory=dict)  # 'results', 'report' (, 'bag') -> Path
    bag_counts: dict = field(default_factory=dict)  # bag topic -> messages, with --bag

    @property
    def succeeded(self) -> bool:
        """Whether every planned attempt reached the goal."""
        return not self.message


class Supervisor:
    """Follows the planner's status during the run: attempt ends, bounds, progress lines."""

    def __init__(self, config: ExperimentConfig, world: World, recorder, start_wall_s: float):
        self.config = config
        self.world = world
        self.recorder = recorder
        self.start_wall_s = start_wall_s
        self.ends: list[AttemptEnd] = []
        self.cut_short: AttemptOutcome | None = None
        self.finished = False
        self._seen = 0  # statuses looked at
        self._attempt_wall_s = start_wall_s  # [s] wall time the running attempt started
        self._next_progress_s = start_wall_s + PROGRESS_EVERY_S

    @property
    def running_attempt(self) -> int:
        """Return the 1-based number of the attempt now running."""
        return len(self.ends) + 1

    def attempt_start_s(self) -> float:
        """Return the stamp [s] at which the running attempt started."""
        return self.ends[-1].stamp_s if self.ends else 0.0

    def done(self) -> bool:
        """Take in the new statuses and tell whether the run is over."""
        statuses = self.recorder.recording.statuses
        while self._seen < len(statuses):
            status, wall_s = statuses[self._seen]
            self._seen += 1
            if status.state.ends_attempt and status.attempt == self.running_attempt:
                self.ends.append(AttemptEnd(status.attempt, status.stamp_s, status.state,
                                            status.local_fields, status.message, wall_s))
                self._attempt_wall_s = wall_s
            self.finished |= status.state is PlannerState.FINISHED
        now = time.monotonic()
        if not self.config.quiet and now >= self._next_progress_s:
            self._next_progress_s = now + PROGRESS_EVERY_S
            print(self.progress_line(now), file=sys.stderr, flush=True)
        if self.finished or len(self.ends) >= self.config.attempts:
            return True
        if self.ends and self.ends[-1].state is PlannerState.UNREACHABLE:
            return True
        sim_s = self.recorder.last_odom_s - self.attempt_start_s()
        if sim_s > self.config.max_attempt_sim_s:
            self.cut_short = AttemptOutcome(self.running_attempt, False, EndReason.SIM_TIMEOUT,
                                            f'{self.config.max_attempt_sim_s:g} s simulated')
            return True
        if now - self._attempt_wall_s > self.config.max_attempt_wall_s:
            self.cut_short = AttemptOutcome(self.running_attempt, False, EndReason.WALL_TIMEOUT,
                                            f'{self.config.max_attempt_wall_s:g} s wall time')
            return True
        return False

    def progress_line(self, now: float) -> str:
        """Return one line: attempt, state, distance to goal, simulated and wall time."""
        statuses = self.recorder.recording.statuses
        status = statuses[-1][0] if statuses else None
        state = status.state.value if status else 'starting'
        distance = (f'{status.distance_to_goal_m:5.2f} m' if status is not None
                    and status.distance_to_goal_m == status.distance_to_goal_m else '   ? m')
        sim_s = max(0.0, self.recorder.last_odom_s)
        attempt = min(self.running_attempt, self.config.attempts)
        return (f'experiment {self.world.name}: attempt {attempt}/{self.config.attempts} '
                f'{state:<17} to goal {distance}  sim {sim_s:7.1f} s  '
                f'wall {now - self.start_wall_s:6.1f} s')

    def outcomes(self) -> tuple[list[AttemptOutcome], list[float]]:
        """Return the outcome of every attempt that ran, and the stamps [s] they ended at."""
        outcomes = [AttemptOutcome(e.attempt, e.state is PlannerState.GOAL_REACHED,
                                   EndReason.GOAL if e.state is PlannerState.GOAL_REACHED
                                   else EndReason.UNREACHABLE,
                                   '' if e.state is PlannerState.GOAL_REACHED else e.message)
                    for e in self.ends[:self.config.attempts]]
        end_stamps = [e.stamp_s for e in self.ends[:self.config.attempts]]
        if self.cut_short is not None:
            outcomes.append(self.cut_short)
            end_stamps.append(self.recorder.last_odom_s)
        return outcomes, end_stamps


def _parameters(values: dict) -> list:
    """Return rclpy parameter overrides of a name -> value dict."""
    from rclpy.parameter import Parameter
    return [Parameter(name, value=value) for name, value in values.items()]


def remove_previous_bag(path: Path):
    """
    Remove the bag folder a previous run left (rosbag2 writes only new folders).

    Only a folder of a bag's own files is removed: anything else in it raises OSError.
    """
    if not path.exists():
        return
    for pattern in BAG_FILES:
        for file in path.glob(pattern):
            file.unlink()
    path.rmdir()


def catch_up_bag(executor, simulator, bag):
    """
    Stop the simulator, let the bag write what is still on its way, then close the bag.

    Spins until the bag holds every scan the simulator published and no message came for
    BAG_QUIET_S (the odometry of the last instant may arrive after its scan), or BAG_CATCH_UP_S.
    """
    executor.remove_node(simulator)
    now = time.monotonic()
    give_up_s, quiet_since_s, written = now + BAG_CATCH_UP_S, now, bag.messages_written
    while now < give_up_s:
        executor.spin_once(timeout_sec=SPIN_STEP_S)
        now = time.monotonic()
        if bag.messages_written != written:
            quiet_since_s, written = now, bag.messages_written
        elif (bag.counts['/scan'] >= simulator.scans_published
              and now - quiet_since_s >= BAG_QUIET_S):
            break
    bag.close()


def run_executor(context):
    """
    Return the executor of a run: rclpy's EventsExecutor where it has one, else single-threaded.

    rclpy has the EventsExecutor from Jazzy's 7.1.4 on (``rclpy.experimental``). It dispatches
    each message as it comes instead of rebuilding a wait set of every node's entities on every
    turn, which took a third of a run. In lockstep the executor does not change a run: 20 runs
    of the backslide suite (10 worlds, both modes, 3 attempts) gave the same rows with both.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def run_experiment(config: ExperimentConfig) -> ExperimentRun:
    """
    Run the nodes on the world, write results.json and report.png, return the outcome.

    The caller chooses the DDS domain (ROS_DOMAIN_ID) before calling; raises WorldError for a
    world that cannot be loaded.
    """
    world = load_world(config.world)
    world_param = world.source or config.world
    out_dir = Path(config.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    memory_file = out_dir / MEMORY_FILE
    memory_file.unlink(missing_ok=True)
    bag_path = out_dir / BAG_DIR
    if config.bag:
        remove_previous_bag(bag_path)

    import rclpy
    from rclpy.context import Context

    from ehpf_ros.nodes.optimiser import Optimiser
    from ehpf_ros.nodes.planner import Planner
    from ehpf_ros.nodes.recorder import Recorder
    from ehpf_ros.nodes.simulator import Simulator

    namespace = f'/experiment_{os.getpid()}_{secrets.token_hex(3)}'
    context = Context()
    # /clock is absolute: into the namespace with it, so two runs on one domain stay apart.
    ros_args = ['experiment', *config.ros_args, '--ros-args', '-r', f'/clock:={namespace}/clock']
    rclpy.init(args=ros_args + ['--log-level', 'warn'] * config.quiet, context=context)
    start_wall_s = time.monotonic()
    nodes = []
    executor = run_executor(context)
    try:
        common = {'context': context, 'namespace': namespace}
        recorder = Recorder(**common)
        nodes.append(recorder)
        bag = None
        if config.bag:
            from ehpf_ros.nodes.bag_recorder import BagRecorder
            bag = BagRecorder(bag_path, **common,
                              parameter_overrides=_parameters({'use_sim_time': True}))
            nodes.append(bag)
        # Planner and optimiser take the pose in the world file's frame, where every attempt
        # starts at the world's start: the simulator's ground truth (its odom goes on across
        # resets, REP 105, and without TF nothing here would tell them map -> odom).
        in_map = {'cli_args': ['--ros-args', '-r', f'odom:={config.pose_topic}']}
        nodes.append(Optimiser(**common, **in_map, parameter_overrides=_parameters({
            'world': world_param, 'mode': config.mode, 'seed': config.seed, 'lockstep': True,
            'memory_file': str(memory_file), 'use_sim_time': True, 'odom_frame': MAP_FRAME})))
        nodes.append(Planner(**common, **in_map, parameter_overrides=_parameters({
            'world': world_param, 'attempts': config.attempts, 'lockstep': True,
            'mode': config.mode, 'seed': config.seed, 'use_sim_time': True,
            'odom_frame': MAP_FRAME})))
        simulator = Simulator(**common, parameter_overrides=_parameters({
            'world': world_param, 'lockstep': True, 'real_time_factor': REAL_TIME_FACTOR,
            'lockstep_timeout_s': LOCKSTEP_TIMEOUT_S, 'seed': config.seed,
            'scan_rate_hz': SCAN_RATE_HZ, 'odom_rate_hz': ODOM_RATE_HZ,
            **config.simulator_overrides, 'lockstep': True}))
        nodes.append(simulator)
        for node in nodes:
            executor.add_node(node)
        supervisor = Supervisor(config, world, recorder, start_wall_s)
        while not supervisor.done():
            executor.spin_once(timeout_sec=SPIN_STEP_S)
        drain_until = time.monotonic() + DRAIN_S
        while time.monotonic() < drain_until:
            executor.spin_once(timeout_sec=SPIN_STEP_S)
        stop_wall_s = time.monotonic()
        if bag is not None:
            catch_up_bag(executor, simulator, bag)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)

    outcomes, end_stamps = supervisor.outcomes()
    results = assemble_results(recorder.recording, world, outcomes, end_stamps, config.seed,
                               config.mode, start_wall_s, stop_wall_s)
    message = failure_message(outcomes, config.attempts)
    results['attempts_planned'] = config.attempts
    results['scans_published'] = simulator.scans_published
    results['wall_time_s'] = round(time.monotonic() - start_wall_s, 3)
    files = {'results': out_dir / RESULTS_FILE, 'report': out_dir / REPORT_FILE}
    if bag is not None:
        files['bag'] = bag_path
    problems = validate_results(results)
    if problems:
        message = '\n'.join([message] * bool(message) + ['results do not match the schema:']
                            + problems)
    # Atomic: a campaign takes a valid results file for a finished run.
    write_atomically(files['results'], json.dumps(results, allow_nan=False) + '\n')
    draw_report(results, world, files['report'])
    if config.animate:
        files.update(animate_attempts(recorder.recording, world, results, end_stamps, out_dir))
    wall_time_s = time.monotonic() - start_wall_s
    return ExperimentRun(results, outcomes, message, wall_time_s, files,
                         dict(bag.counts) if bag is not None else {})


def animate_attempts(recording, world, results: dict, end_stamps: list[float],
                     out_dir: Path) -> dict[str, Path]:
    """Write ``attempt_<k>.gif`` for every attempt that ran; return them by file key."""
    from ehpf_ros.evaluation.animation import animate_attempt
    odom = np.array(recording.odom, dtype=float).reshape(-1, 4)
    files = {}
    began = float(odom[0, 0]) if len(odom) else 0.0
    for k, (ended, record) in enumerate(zip(end_stamps, results['attempts']), start=1):
        files[f'animation_{k}'] = animate_attempt(
            world, odom, began, ended, k, out_dir / ANIMATION_FILE.format(k),
            record.get('waited_at') or ())
        began = ended
    return files


def parse_arguments(argv: list[str]) -> ExperimentConfig:
    """Return the configuration of a command line; its ROS arguments go to the Context."""
    from rclpy.utilities import remove_ros_args
    parser = argparse.ArgumentParser(
        prog='experiment', description='Run the EHPF simulator, planner and optimiser for N '
        'attempts on a world, compare with the global harmonic field path and the shortest '
        'path, and write results.json and report.png.')
    parser.add_argument('--world', required=True,
                        help='a world name under config/worlds/ or a path to a world YAML file')
    parser.add_argument('--attempts', type=int, default=3, help='attempts to run (default 3)')
    parser.add_argument('--out', required=True, type=Path, help='output folder')
    parser.add_argument('--seed', type=int, default=0, help='seed of every node (default 0)')
    parser.add_argument('--mode', choices=MODES, default='explore',
                        help="the optimiser's mode (default explore)")
    parser.add_argument('--max-attempt-sim-s', type=float, default=DEFAULT_MAX_ATTEMPT_SIM_S,
                        help='simulated seconds after which an attempt counts as failed '
                        f'(default {DEFAULT_MAX_ATTEMPT_SIM_S:g})')
    parser.add_argument('--max-attempt-wall-s', type=float, default=DEFAULT_MAX_ATTEMPT_WALL_S,
                        help='wall seconds after which an attempt counts as failed '
                        f'(default {DEFAULT_MAX_ATTEMPT_WALL_S:g})')
    parser.add_argument('--bag', action='store_true',
                        help='record the topics into the MCAP rosbag2 folder OUT/bag '
                        '(needs the rosbags package)')
    parser.add_argument('--animate', action='store_true',
                        help='write OUT/attempt_K.gif, a short animation of each attempt')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress lines, and only warnings from the nodes')
    args = parser.parse_args(remove_ros_args(['experiment', *argv])[1:])
    if args.attempts < 1:
        parser.error('--attempts must be at least 1')
    if not (args.max_attempt_sim_s > 0 and args.max_attempt_wall_s > 0):
        parser.error('the bounds must be positive')
    if args.bag and importlib.util.find_spec('rosbags') is None:
        parser.error('--bag needs the rosbags package: pip install rosbags')
    return ExperimentConfig(world=args.world, attempts=args.attempts, out_dir=args.out,
                            seed=args.seed, mode=args.mode,
                            max_attempt_sim_s=args.max_attempt_sim_s,
                            max_attempt_wall_s=args.max_attempt_wall_s, quiet=args.quiet,
                            ros_args=tuple(argv), bag=args.bag, animate=args.animate)


def isolate_dds():
    """Pick a random DDS domain in 1..80 and discovery on this machine, unless already set."""
    if 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(1 + secrets.randbelow(80))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def main(argv=None) -> int:
    """Run the experiment command; return 0 iff every attempt reached the goal."""
    argv = sys.argv[1:] if argv is None else list(argv)
    config = parse_arguments(argv)
    isolate_dds()
    try:
        run = run_experiment(config)
    except WorldError as error:
        print(f'experiment: cannot load the world: {error}', file=sys.stderr)
        return EXIT_USAGE
    print(format_table(run.results))
    print(f'experiment: {run.wall_time_s:.1f} s wall time; results in {run.files["results"]}, '
          f'figure in {run.files["report"]}')
    animations = [str(path) for key, path in run.files.items() if key.startswith('animation_')]
    if animations:
        print(f'experiment: animations in {", ".join(animations)}')
    if run.bag_counts:
        print(f'experiment: bag in {run.files["bag"]}: {sum(run.bag_counts.values())} '
              f'messages, {run.bag_counts["/scan"]} of {run.results["scans_published"]} '
              'scans')
    if not run.succeeded:
        print(f'experiment: FAILED on {run.results["world"]}:\n{run.message}', file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
