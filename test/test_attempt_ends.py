"""Tests of the optimiser's attempt ends: the attempt in progress, its end, new runs."""

import numpy as np
import pytest

from ehpf_ros.learning.routes import Mode
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.nodes.attempt_ends import attempt_end, AttemptEnds
from ehpf_ros.nodes.memory_keeper import MemoryKeeper, status_record
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.world.model import load_world

S = 1_000_000_000  # [ns] a second
PATH = np.array([[0.0, 0.0], [1.0, 0.0]])
POINTS = np.array([[0.5, 0.5]])


@pytest.fixture
def keeper(tmp_path):
    world = load_world('two_walls')
    return MemoryKeeper(tmp_path / 'memory.json', world.name, Mode.EXPLORE,
                        SensedMap.for_world(world, 0.1))


def end(attempt: int, stamp_ns: int, state=PlannerState.GOAL_REACHED) -> PlannerStatus:
    return PlannerStatus(state, attempt, stamp_ns / S)


def test_the_attempt_in_progress_is_kept_in_the_memory(keeper):
    ends = AttemptEnds(keeper)
    assert not ends.add_path(1 * S, PATH)
    assert keeper.dirty
    np.testing.assert_array_equal(keeper.memory.current.driven_path, PATH)
    assert len(keeper.memory.current.projected_points) == 0
    assert not ends.add_points(1 * S, POINTS)
    np.testing.assert_array_equal(keeper.memory.current.projected_points, POINTS)
    assert not keeper.memory.current.reached_goal


def test_an_end_waits_for_the_path_and_points_of_its_instant_and_is_recorded_once(keeper):
    ends = AttemptEnds(keeper)
    ends.add_path(1 * S, PATH)
    ends.add_points(1 * S, POINTS)
    status = end(1, 2 * S)
    assert ends.is_new_end(status) and not ends.await_data(status, 2 * S)
    assert not ends.is_new_end(status)  # pending already
    assert not ends.add_path(2 * S, PATH[::-1])
    assert ends.add_points(2 * S, POINTS)
    assert ends.record() == (status, 2 * S)
    [attempt] = keeper.memory.attempts
    np.testing.assert_array_equal(attempt.driven_path, PATH[::-1])
    assert attempt.reached_goal and keeper.memory.current is None
    assert ends.last_stamp_ns == 2 * S and not ends.is_new_end(status)
    assert ends.unevolved() == (status, 2 * S)
    ends.evolved(status, 2 * S)
    assert ends.unevolved() is None and keeper.memory.status == status_record(status, 2 * S)


def test_a_status_that_ends_nothing_is_no_new_end(keeper):
    assert not AttemptEnds(keeper).is_new_end(end(1, S, PlannerState.DRIVING))


def test_an_earlier_status_starts_a_new_run_and_drops_what_came_later(keeper):
    keeper.memory.status = status_record(end(2, 10 * S), 10 * S)
    ends = AttemptEnds(keeper)
    assert ends.last_end == (2, 10 * S)
    assert not ends.is_new_end(end(2, 11 * S))  # handled before the restart
    ends.add_path(12 * S, PATH)  # after the last end: the run before's
    ends.add_points(1 * S, POINTS)
    assert ends.start_new_run(end(3, 12 * S), 12 * S) is None  # a later status: same run
    assert ends.start_new_run(end(1, 2 * S, PlannerState.DRIVING), 2 * S) == (2, 10 * S)
    assert ends.last_end is None and ends.path is None
    assert ends.points[0] == 1 * S
    assert ends.is_new_end(end(1, 3 * S))


def test_a_waiting_status_tells_of_the_goal_reached_before_it():
    waiting = end(2, 7 * S, PlannerState.WAITING_FOR_ROUTE)
    assert attempt_end(waiting) == end(2, 7 * S)
    assert attempt_end(end(2, 7 * S, PlannerState.UNREACHABLE)).state is PlannerState.UNREACHABLE
    assert attempt_end(end(2, 7 * S, PlannerState.DRIVING)) is None


def test_an_end_missed_is_recorded_from_the_repeated_waiting_status_and_only_once(keeper):
    """An optimiser down at the goal hears the waiting status the planner repeats after it."""
    ends = AttemptEnds(keeper)
    ends.add_path(2 * S, PATH)
    ends.add_points(2 * S, POINTS)
    status = attempt_end(end(1, 2 * S, PlannerState.WAITING_FOR_ROUTE))
    assert ends.is_new_end(status) and ends.await_data(status, 2 * S)
    assert ends.record() == (end(1, 2 * S), 2 * S)
    [attempt] = keeper.memory.attempts
    assert attempt.reached_goal
    np.testing.assert_array_equal(attempt.driven_path, PATH)
    # The same end once more (the planner repeats it until the route comes), or its goal status.
    assert not ends.is_new_end(status) and not ends.is_new_end(end(1, 2 * S))
