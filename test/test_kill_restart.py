"""
kill -9 of each node in the middle of an attempt, restarted by bench/kill_bench.py's supervisor.

The three nodes run as separate processes, as their console scripts run them, on this run's DDS
domain. Each test kills one node 5 simulated seconds into an attempt of 2 (the planner in
attempt 2, where it must go on counting from 2, the others in attempt 1) and starts it again
(the planner at that attempt, the simulator where the world stood, the optimiser as it was).
The optimiser is also killed 5 s into attempt 1 and started again only once attempt 1 has
ended: down at the goal, it must learn of it from the waiting status the planner repeats (in CI
a restart slowed by load once missed the end of attempt 1 so, and the memory kept only attempt
2).
Whatever is lost, the run must complete: both attempts at the goal, no contact, the memory file
loading at the kill and at the end with both attempts in it, and attempt 2 within the explore
budget of attempt 1, the planner's own promise, kill or no kill.
"""

from conftest import load_bench
import pytest

from ehpf_ros.nodes.planner import SETTINGS as PLANNER_SETTINGS
from ehpf_ros.planning.status import PlannerState

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ATTEMPTS = 2
KILL_AFTER_S = 5.0  # [s] simulated time into the attempt
WALL_BOUND_S = 300.0  # [s] a run that has not completed by then has failed
BUDGET = PLANNER_SETTINGS['explore_budget'].default


@pytest.fixture(scope='module')
def kill_bench():
    """Load bench/kill_bench.py as a module."""
    return load_bench('kill_bench')


@pytest.mark.parametrize('node, attempt, down_until_end', [
    ('simulator', 1, False), ('planner', 2, False), ('optimiser', 1, False),
    ('optimiser', 1, True)])
def test_a_killed_node_restarted_mid_attempt_loses_no_attempt(kill_bench, tmp_path, node,
                                                              attempt, down_until_end):
    """SIGKILL mid-attempt, restart: both attempts reach the goal, the memory always loads."""
    run = kill_bench.run_with_kill(node, attempt, KILL_AFTER_S, 'two_walls', ATTEMPTS,
                                   folder=tmp_path, wall_bound_s=WALL_BOUND_S,
                                   down_until_end=down_until_end)
    print('\n' + kill_bench.run_line(run))
    assert run.killed, run.message
    assert [(k, state) for k, state, _ in run.ends] == [
        (k, PlannerState.GOAL_REACHED) for k in range(1, ATTEMPTS + 1)], run.message
    assert run.collisions == 0
    assert run.jumps[0] == 0  # no reset in attempt 1: a restarted simulator resumes the pose
    assert run.memory_at_kill_ok, run.memory_at_kill
    assert run.memory_at_end_ok and run.memory_attempts == ATTEMPTS, run.message
    assert run.lengths_m[1] <= (1.0 + BUDGET) * run.lengths_m[0]


def test_a_gap_in_what_was_heard_is_driven_and_a_reset_is_a_jump(kill_bench):
    """Poses 1.1 s and 0.4 m apart were driven (not heard); 8 m in 0.1 s is a reset."""
    odom = [(0.0, 0.0, 0.0, 0.0), (0.1, 0.03, 0.0, 0.0), (0.2, 0.06, 0.0, 0.0),
            (1.3, 0.46, 0.0, 0.0),  # a restarted simulator went on before it was heard
            (1.4, 8.0, 7.0, 0.0),  # the reset to the start
            (1.5, 8.0, 6.95, 0.0)]
    lengths, jumps = kill_bench.attempt_lengths(odom, [1.35, 2.0])
    assert lengths == pytest.approx([0.46, 0.05]) and jumps == [0, 0]
    lengths, jumps = kill_bench.attempt_lengths(odom, [2.0])
    assert lengths == pytest.approx([0.51]) and jumps == [1]
    # The same 0.4 m in one ground truth period is a jump too.
    lengths, jumps = kill_bench.attempt_lengths([(0.0, 0.0, 0.0, 0.0), (0.1, 0.4, 0.0, 0.0)],
                                                [1.0])
    assert lengths == [0.0] and jumps == [1]
