"""
The experiment command end to end: the real nodes in a subprocess, results.json and report.png.

Slow (tens of seconds per run) but part of the normal suite: the runs of two_walls are shared by
the tests through a module fixture, which records a bag too (where rosbags is installed).
"""

import importlib.util
import json
import os
from pathlib import Path
import random
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from ehpf_ros.evaluation.experiment import ExperimentConfig, Supervisor
from ehpf_ros.evaluation.recording import attempt_path, DECIMALS, EndReason, Recording
from ehpf_ros.evaluation.results_schema import validate_results
from ehpf_ros.evaluation.shortest_path import min_clearance
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.world.model import load_world, path_length

END_TO_END = [pytest.mark.slow, pytest.mark.ros,
              pytest.mark.skipif(importlib.util.find_spec('ehpf_ros.nodes.planner') is None,
                                 reason='the planner node is not there yet')]

RUN_TIMEOUT_S = 240.0  # [s] wall bound of one experiment subprocess
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
MIN_PNG_BYTES = 50_000  # a drawn 17 x 10 in figure is far larger; an empty one is smaller
MIN_POINTS_PER_M = 10.0
HAVE_ROSBAGS = importlib.util.find_spec('rosbags') is not None


def end_to_end(test):
    """Mark a test as an end-to-end run of the experiment."""
    for mark in END_TO_END:
        test = mark(test)
    return test


def start_experiment(out_dir, world='two_walls', attempts=2, seed=0, extra=(), domain=None):
    """Start ``python -m ehpf_ros.evaluation.experiment``; return its Popen (pipes out, err)."""
    env = dict(os.environ)
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    command = [sys.executable, '-m', 'ehpf_ros.evaluation.experiment', '--world', str(world),
               '--attempts', str(attempts), '--seed', str(seed), '--out', str(out_dir),
               '--quiet', *extra]
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def finish(process):
    """Wait for an experiment and return (exit code, stdout, stderr, results dict or None)."""
    try:
        stdout, stderr = process.communicate(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        stdout, stderr = process.communicate()
        pytest.fail(f'experiment did not finish in {RUN_TIMEOUT_S} s:\n{stderr[-3000:]}')
    out_dir = Path(process.args[process.args.index('--out') + 1])
    results_file = out_dir / 'results.json'
    results = json.loads(results_file.read_text()) if results_file.exists() else None
    return process.returncode, stdout, stderr, results


def other_domains(count):
    """Return ``count`` DDS domain ids in 1..80, distinct from each other and from ours."""
    ours = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    return random.SystemRandom().sample([d for d in range(1, 81) if d != ours], count)


@pytest.fixture(scope='module', name='two_walls_run')
def two_walls_run_fixture(tmp_path_factory):
    """Run two_walls with 2 attempts (and --bag) once for the module, over a stale memory file."""
    out_dir = tmp_path_factory.mktemp('two_walls')
    (out_dir / 'optimiser_memory.json').write_text('{"stale": true}')
    code, stdout, stderr, results = finish(start_experiment(
        out_dir, extra=('--bag',) * HAVE_ROSBAGS))
    return {'code': code, 'stdout': stdout, 'stderr': stderr, 'results': results,
            'out': out_dir}


@end_to_end
def test_two_walls_end_to_end(two_walls_run):
    """Exit 0, valid results whose measures are those of their own paths, a drawn PNG."""
    run = two_walls_run
    assert run['code'] == 0, run['stderr'][-3000:]
    results = run['results']
    assert validate_results(results) == []
    world = load_world('two_walls')
    assert [a['attempt'] for a in results['attempts']] == [1, 2]
    for attempt in results['attempts']:
        path = np.array(attempt['path'])
        assert attempt['reached_goal'] is True
        assert attempt['path_length_m'] == pytest.approx(path_length(path), rel=1e-12)
        assert attempt['min_clearance_m'] == pytest.approx(min_clearance(world, path),
                                                           abs=1e-12)
        assert len(path) / attempt['path_length_m'] >= MIN_POINTS_PER_M
        assert np.linalg.norm(path[0] - np.array(world.start[:2])) < 0.01
        assert np.linalg.norm(path[-1] - np.array(world.goal)) < 0.5
        assert attempt['sim_time_s'] > 0
        if attempt['attempt'] == 1:  # local fields through unseen walls
            assert attempt['local_fields'] >= 1 and attempt['route_kind'] == 'explored'
        else:  # the evolved route, checked and driven as it is
            assert attempt['route_kind'] in ('proven', 'bet') and attempt['routes_refused'] == 0
        # The shortest attempt so far, this one included (the planner's own measure).
        assert attempt['best_length_m'] == pytest.approx(min(
            a['path_length_m'] for a in results['attempts'][:attempt['attempt']]), rel=0.02)
        assert attempt['path_length_m'] >= results['shortest_path_m'] * 0.97
    assert results['shortest_path_m'] == pytest.approx(12.0, abs=1.0)
    png = (run['out'] / 'report.png').read_bytes()
    assert png[:8] == PNG_SIGNATURE and len(png) > MIN_PNG_BYTES
    assert 'attempt 1' in run['stdout'] and 'results.json' in run['stdout']
    # The stale memory planted before the run was removed, not moved aside and read.
    assert sorted(p.name for p in run['out'].iterdir()
                  if p.name.startswith('optimiser_memory.json.')) == []


def bag_stamp_s(stamp) -> float:
    """Return a deserialised builtin_interfaces/Time in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


@end_to_end
@pytest.mark.skipif(not HAVE_ROSBAGS, reason='rosbags is not installed')
def test_two_walls_bag_holds_the_run(two_walls_run):
    """The bag opens with rosbags: its topics and types, every scan, /clock, the driven path."""
    from rosbags.highlevel import AnyReader

    assert two_walls_run['code'] == 0, two_walls_run['stderr'][-3000:]
    results = two_walls_run['results']
    bag = two_walls_run['out'] / 'bag'
    assert 'experiment: bag in' in two_walls_run['stdout']
    with AnyReader([bag]) as reader:  # the definitions come from the MCAP file itself
        topics = {c.topic: c for c in reader.connections}
        assert {topic: c.msgtype for topic, c in topics.items()} == {
            '/clock': 'rosgraph_msgs/msg/Clock', '/scan': 'sensor_msgs/msg/LaserScan',
            '/odom': 'nav_msgs/msg/Odometry', '/ground_truth/odom': 'nav_msgs/msg/Odometry',
            '/cmd_vel': 'geometry_msgs/msg/Twist', '/walls': 'visualization_msgs/msg/MarkerArray',
            '/ehpf/status': 'diagnostic_msgs/msg/DiagnosticArray',
            '/ehpf/path': 'nav_msgs/msg/Path', '/ehpf/local_path': 'nav_msgs/msg/Path',
            '/ehpf/projected_points': 'geometry_msgs/msg/PoseArray',
            '/ehpf/local_field': 'nav_msgs/msg/OccupancyGrid',
            '/ehpf/evolved_path': 'nav_msgs/msg/Path', '/ehpf/proven_path': 'nav_msgs/msg/Path'}
        # Every scan of the run, as the simulator counted them.
        assert topics['/scan'].msgcount == results['scans_published'] > 0
        assert topics['/walls'].msgcount == 1
        assert topics['/ehpf/evolved_path'].msgcount >= 1
        assert topics['/ehpf/local_field'].msgcount >= results['attempts'][0]['local_fields']

        def read(topic):
            return [(t, reader.deserialize(raw, c.msgtype))
                    for c, t, raw in reader.messages(connections=[topics[topic]])]

        clocks = [bag_stamp_s(msg.clock) for _, msg in read('/clock')]
        odoms, truths = ([(bag_stamp_s(msg.header.stamp), msg.pose.pose.position.x,
                           msg.pose.pose.position.y, 0.0) for _, msg in read(topic)]
                         for topic in ('/odom', '/ground_truth/odom'))
    assert np.all(np.diff(clocks) > 0) and clocks[0] == 0.0
    assert len(odoms) == len(clocks)  # one odometry per instant, the last one too
    # Attempt 1 (the odom frame is the map frame until the first reset, and the odometry has no
    # noise here): the bag's /odom gives the path results.json recorded, pose by pose.
    attempt = results['attempts'][0]
    driven = attempt_path(odoms, 1, [attempt['sim_time_s']])
    assert driven.tolist() == attempt['path']
    # One pose at its stamp, half way through attempt 1: the true pose the recorder kept.
    stamp_s, x, y, _ = odoms[len(driven) // 2]
    assert 0 < stamp_s < attempt['sim_time_s']
    assert [(t, tx, ty) for t, tx, ty, _ in truths if t == stamp_s] == [(stamp_s, x, y)]
    assert [round(x, DECIMALS), round(y, DECIMALS)] in attempt['path']


@end_to_end
def test_same_seed_gives_the_same_paths_under_load(two_walls_run, tmp_path):
    """Two concurrent runs of the same seed drive the first run's paths (lengths within 1 %)."""
    assert two_walls_run['code'] == 0, two_walls_run['stderr'][-3000:]
    reference = [a['path_length_m'] for a in two_walls_run['results']['attempts']]
    processes = [start_experiment(tmp_path / f'run{k}', domain=domain)
                 for k, domain in enumerate(other_domains(2))]
    for process in processes:
        code, _, stderr, results = finish(process)
        assert code == 0, stderr[-3000:]
        lengths = [a['path_length_m'] for a in results['attempts']]
        assert lengths == pytest.approx(reference, rel=0.01)


def boxed_goal_world(tmp_path):
    """
    Write a 5 m x 5 m world whose goal sits inside a closed box of four walls.

    The box stands 1.3 m from the outer walls, so that the robot can drive round it and see
    all four faces. (Wedged 0.5 m from them, narrower than the planner's 2 (r + margin), its far
    faces stay unseen and the way in, for all the robot knows, open.)
    """
    gx, gy, half = 3.0, 3.0, 0.6  # goal and half the box side [m]: 0.55 m from wall surfaces
    box = [[gx - half, gy - half, gx + half, gy - half], [gx + half, gy - half, gx + half,
                                                          gy + half],
           [gx + half, gy + half, gx - half, gy + half], [gx - half, gy + half, gx - half,
                                                          gy - half]]
    world = {'name': 'boxed_goal', 'bounds': [0.0, 0.0, 5.0, 5.0], 'wall_thickness': 0.1,
             'walls': box, 'robot': {'radius': 0.2}, 'start': [1.0, 1.0, 45.0],
             'goal': [gx, gy], 'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360}}
    path = tmp_path / 'boxed_goal.yaml'
    path.write_text(yaml.safe_dump(world))
    return path


@end_to_end
def test_unreachable_goal_fails_clearly(tmp_path):
    """A boxed-in goal: found enclosed well inside the bound, non-zero exit, a clear message."""
    world_file = boxed_goal_world(tmp_path)
    assert load_world(world_file).name == 'boxed_goal'
    code, stdout, stderr, results = finish(start_experiment(
        tmp_path / 'out', world=world_file, attempts=1,
        extra=('--max-attempt-sim-s', '90')))
    assert code != 0
    assert validate_results(results) == []
    assert [a['reached_goal'] for a in results['attempts']] == [False]
    # The planner says so (about 24 s simulated here), not the supervisor's 90 s bound.
    assert 'found the goal unreachable' in stderr and 'enclosed by sensed walls' in stderr
    assert 'simulated-time bound' not in stderr
    assert results['attempts'][0]['sim_time_s'] < 45.0
    assert results['shortest_path_m'] is None
    assert 'attempt 1 of 1 did not reach the goal' in stderr
    assert (tmp_path / 'out' / 'report.png').read_bytes()[:8] == PNG_SIGNATURE


class FakeRecorder:
    """What the supervisor reads of the recorder: its recording and the newest odom stamp."""

    def __init__(self):
        self.recording = Recording()
        self.last_odom_s = 0.0

    def hear(self, state, attempt, stamp_s, message=''):
        """Add a status heard now."""
        self.recording.statuses.append((PlannerStatus(state, attempt, stamp_s,
                                                      message=message), time.monotonic()))
        self.last_odom_s = max(self.last_odom_s, stamp_s)


def supervisor(attempts, **bounds):
    """Return a quiet supervisor over a fake recorder, and the recorder."""
    recorder = FakeRecorder()
    config = ExperimentConfig(world='two_walls', attempts=attempts, out_dir=Path('.'),
                              quiet=True, **bounds)
    return Supervisor(config, load_world('two_walls'), recorder, time.monotonic()), recorder


def test_supervisor_ends_after_the_last_attempt_and_on_unreachable():
    """Every attempt ended: done; an unreachable attempt ends the run early with its reason."""
    sup, rec = supervisor(2)
    rec.hear(PlannerState.GOAL_REACHED, 1, 40.0)
    rec.hear(PlannerState.WAITING_FOR_ROUTE, 1, 40.0)
    assert not sup.done() and sup.running_attempt == 2
    rec.hear(PlannerState.GOAL_REACHED, 2, 70.0)
    assert sup.done()
    outcomes, ends = sup.outcomes()
    assert [(o.attempt, o.reached_goal) for o in outcomes] == [(1, True), (2, True)]
    assert ends == [40.0, 70.0]

    sup, rec = supervisor(3)
    rec.hear(PlannerState.UNREACHABLE, 1, 25.0, 'no frontier left')
    assert sup.done()
    outcomes, ends = sup.outcomes()
    assert [(o.attempt, o.reached_goal, o.reason, o.detail) for o in outcomes] == [
        (1, False, EndReason.UNREACHABLE, 'no frontier left')]


def test_supervisor_cuts_an_attempt_at_its_simulated_time_bound():
    """The bound counts from the end of the attempt before; the cut attempt ends now."""
    sup, rec = supervisor(3, max_attempt_sim_s=100.0)
    rec.hear(PlannerState.GOAL_REACHED, 1, 60.0)
    rec.hear(PlannerState.DRIVING, 2, 150.0)
    assert not sup.done()
    rec.last_odom_s = 160.5
    assert sup.done()
    outcomes, ends = sup.outcomes()
    assert [(o.attempt, o.reached_goal, o.reason) for o in outcomes] == [
        (1, True, EndReason.GOAL), (2, False, EndReason.SIM_TIMEOUT)]
    assert ends == [60.0, 160.5]


def test_supervisor_cuts_an_attempt_at_its_wall_time_bound():
    """A stalled system (no status, no odom) ends at the wall bound, the attempt failed."""
    sup, rec = supervisor(1, max_attempt_wall_s=0.05)
    assert not sup.done()
    time.sleep(0.1)
    assert sup.done()
    outcomes, _ = sup.outcomes()
    assert [(o.attempt, o.reached_goal, o.reason) for o in outcomes] == [
        (1, False, EndReason.WALL_TIMEOUT)]
