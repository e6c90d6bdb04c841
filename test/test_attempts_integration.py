"""
Three attempts of two_walls through the real simulator, planner and optimiser.

All in one process on one private context and one SingleThreadedExecutor, the simulator in
lockstep with a high real-time factor (the experiment's set-up,
:mod:`ehpf_ros.evaluation.experiment`); the driven lengths come from the simulator's ground truth
(``ground_truth/odom``) with ehpf_ros.world.model.path_length. Planner and optimiser take that
ground truth too (the world file's frame, in which every attempt starts at the start, as the
experiment does).
"""

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt32

from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.nodes import conversions as conv
from ehpf_ros.nodes.optimiser import Optimiser
from ehpf_ros.nodes.simulator import LATCHED, Simulator
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import load_world, path_length

pytestmark = pytest.mark.ros
# The planner node lands separately; until it does, this file skips.
Planner = pytest.importorskip('ehpf_ros.nodes.planner').Planner

ATTEMPTS = 3
RUN_WALL_S = 240.0  # [s] bound of one three-attempt run
DEEP = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
WORLD = load_world('two_walls')


class Watcher(Node):
    """Records the odometry (ground truth), the collision counts and the attempt ends."""

    def __init__(self, context, namespace):
        super().__init__('watcher', context=context, namespace=namespace)
        self.odom = []  # (stamp [s], x, y)
        self.collisions = []
        self.ends = {}  # attempt -> (state, stamp [s])
        self.finished = False
        self.create_subscription(Odometry, 'ground_truth/odom', self._on_odom, DEEP)
        self.create_subscription(UInt32, 'collisions', self._on_collisions, LATCHED)
        self.create_subscription(DiagnosticArray, 'ehpf/status', self._on_status, DEEP)

    def _on_odom(self, msg):
        x, y, _ = conv.pose_from_odometry(msg)
        self.odom.append((conv.seconds_from_stamp(msg.header.stamp), x, y))

    def _on_collisions(self, msg):
        self.collisions.append(msg.data)

    def _on_status(self, msg):
        status = conv.status_from_message(msg)
        if status is None:
            return
        if status.state.ends_attempt:
            self.ends.setdefault(status.attempt, (status.state, status.stamp_s))
        self.finished |= status.state is PlannerState.FINISHED
        self.finished |= status.state is PlannerState.UNREACHABLE

    def driven(self, attempt):
        """Return the odometry trace (N, 2) of an attempt: after the last end, up to its own."""
        begin = self.ends[attempt - 1][1] if attempt > 1 else -np.inf
        end = self.ends[attempt][1]
        trace = sorted(o for o in self.odom if begin < o[0] <= end)
        return np.array([o[1:] for o in trace])


def run_attempts(context, namespace, mode, memory_file, spin_until):
    """Run three attempts in one executor; return the watcher."""
    executor = SingleThreadedExecutor(context=context)
    common = {'context': context, 'namespace': namespace}

    def overrides(values):
        return [Parameter(k, value=v) for k, v in values.items()]

    watcher = Watcher(context, namespace)
    in_map = {'cli_args': ['--ros-args', '-r', 'odom:=ground_truth/odom']}
    nodes = [watcher,
             Optimiser(**common, **in_map, parameter_overrides=overrides({
                 'mode': mode, 'memory_file': str(memory_file), 'use_sim_time': True,
                 'odom_frame': 'map'})),
             Planner(**common, **in_map, parameter_overrides=overrides({
                 'attempts': ATTEMPTS, 'lockstep': True, 'use_sim_time': True,
                 'odom_frame': 'map'})),
             Simulator(**common, parameter_overrides=overrides({
                 'lockstep': True, 'real_time_factor': 1000.0, 'lockstep_timeout_s': 60.0}))]
    try:
        for node in nodes:
            executor.add_node(node)
        spin_until(executor, lambda: watcher.finished, RUN_WALL_S)
        spin_until(executor, lambda: False, 0.3)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
    return watcher


@pytest.mark.parametrize('mode', ['conservative', 'explore'])
def test_three_attempts_reach_the_goal_and_get_shorter(ros_context, ros_namespace,
                                                       tmp_path, spin_until, mode):
    """Every attempt reaches the goal without a collision; the evolved attempts pay off."""
    watcher = run_attempts(ros_context, ros_namespace, mode, tmp_path / 'memory.json',
                           spin_until)
    assert sorted(watcher.ends) == [1, 2, 3]
    assert all(state is PlannerState.GOAL_REACHED for state, _ in watcher.ends.values())
    assert max(watcher.collisions, default=0) == 0
    lengths = [path_length(watcher.driven(k)) for k in (1, 2, 3)]
    reference = shortest_path(WORLD).length_m
    print(f'{mode}: driven {[round(v, 3) for v in lengths]} m, shortest {reference:.3f} m, '
          f'ratios {[round(v / reference, 3) for v in lengths]}, clearance '
          f'{[round(min_clearance(WORLD, watcher.driven(k)), 3) for k in (1, 2, 3)]} m')
    for k in (1, 2, 3):
        trace = watcher.driven(k)
        np.testing.assert_allclose(trace[0], WORLD.start[:2], atol=0.05)
        assert np.linalg.norm(trace[-1] - np.asarray(WORLD.goal)) < 0.3
        assert min_clearance(WORLD, trace) > 0.0
    if mode == 'conservative':
        assert lengths[1] <= lengths[0] and lengths[2] <= lengths[1], lengths
    else:
        # Attempt 3 is the shortest of the three: once the route has converged, attempts 2
        # and 3 drive the same route and tie, so shorter than attempt 1, no longer than 2.
        assert lengths[2] < lengths[0] and lengths[2] <= lengths[1], lengths
        # The target: attempt 3 within 1.08 x the shortest collision-free path.
        assert lengths[2] <= 1.08 * shortest_path(WORLD).length_m, lengths
