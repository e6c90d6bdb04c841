"""The recording's results assembly: attempts told apart by stamps, measures, regions, example."""

import math

import numpy as np
import pytest
import shapely

from ehpf_ros.evaluation.recording import (assemble_results, attempt_collisions, attempt_ends,
                                           attempt_of_stamps, attempt_path, AttemptOutcome,
                                           beam_ends, chosen_by_search, distinct_segments,
                                           EndReason, failure_message, LocalField,
                                           OUTLINE_TOLERANCE_M, Recording, route_followed, Scan,
                                           sensed_region, simplified_outlines)
from ehpf_ros.evaluation.results_schema import validate_results
from ehpf_ros.evaluation.shortest_path import min_clearance
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.world.model import load_world, path_length

SPEED_MPS = 0.5  # [m/s]
RATE_HZ = 10.0  # [Hz] odometry and scans


def status(state, attempt, stamp, local_fields=0, message=''):
    """Return a (PlannerStatus, wall [s]) pair as the recorder keeps it."""
    return (PlannerStatus(state, attempt, stamp, message=message, local_fields=local_fields),
            100.0 + stamp)


def straight_odom(a, b, t0, speed=SPEED_MPS, rate=RATE_HZ):
    """Return odometry records (stamp, x, y, yaw) driving from a to b from stamp t0."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    steps = int(math.ceil(np.linalg.norm(b - a) / speed * rate))
    yaw = math.atan2(*(b - a)[::-1])
    return [(t0 + i / rate, *(a + (b - a) * i / steps), yaw) for i in range(steps + 1)]


@pytest.fixture(name='two_walls')
def two_walls_world():
    """Return the two_walls world."""
    return load_world('two_walls')


def test_stamps_split_at_attempt_ends():
    """A stamp equal to an end belongs to the attempt it ends; later ones to the next."""
    ends = [10.0, 25.0]
    assert attempt_of_stamps(np.array([0.0, 9.9, 10.0, 10.1, 25.0, 30.0]), ends).tolist() == [
        1, 1, 1, 2, 2, 3]
    assert attempt_of_stamps(np.array([5.0]), []).tolist() == [1]


def test_first_end_of_each_attempt_counts_once():
    """Repeated end statuses and ends out of turn are ignored."""
    statuses = [status(PlannerState.DRIVING, 1, 1.0),
                status(PlannerState.GOAL_REACHED, 1, 10.0, 4),
                status(PlannerState.GOAL_REACHED, 1, 10.0, 4),
                status(PlannerState.WAITING_FOR_ROUTE, 2, 10.0),
                status(PlannerState.UNREACHABLE, 3, 12.0),
                status(PlannerState.UNREACHABLE, 2, 20.0, 7, 'no frontier left')]
    ends = attempt_ends(statuses)
    assert [(e.attempt, e.stamp_s, e.state, e.local_fields) for e in ends] == [
        (1, 10.0, PlannerState.GOAL_REACHED, 4), (2, 20.0, PlannerState.UNREACHABLE, 7)]


def test_path_of_each_attempt_from_odometry():
    """Each attempt's path is its odometry in stamp order, the resting repeats dropped."""
    leg1 = straight_odom((1.0, 1.0), (4.0, 1.0), 0.0)  # 3 m in 6 s
    rest = [(6.0 + 0.1 * i, 4.0, 1.0, 0.0) for i in range(1, 4)]  # waiting at the goal
    leg2 = straight_odom((1.0, 1.0), (1.0, 3.0), 6.4)  # 2 m after the reset
    odom = leg1 + rest + leg2
    odom[3], odom[4] = odom[4], odom[3]  # one pair out of order
    ends = [6.3, leg2[-1][0]]
    first, second = attempt_path(odom, 1, ends), attempt_path(odom, 2, ends)
    assert path_length(first) == pytest.approx(3.0, abs=1e-9)
    assert path_length(second) == pytest.approx(2.0, abs=1e-9)
    assert len(first) == len(leg1) and np.all(np.diff(first[:, 0]) > 0)
    assert second[0].tolist() == [1.0, 1.0]
    assert len(first) / path_length(first) >= 10.0


def test_collisions_are_the_last_count_of_each_attempt():
    """Counts pair with odometry one to one and restart at the reset."""
    odom = [(t, 0.0, 0.0, 0.0) for t in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)]
    counts = [0, 1, 1, 2, 0, 0]
    ends = [0.3, 0.5]
    assert [attempt_collisions(odom, counts, k, ends) for k in (1, 2)] == [2, 0]
    assert attempt_collisions(odom, counts[:-1], 2, ends) == 2  # one lost: the upper bound
    assert attempt_collisions(odom, [], 1, ends) == 0


def test_segments_once_and_route_of_the_attempt_before():
    """Repeated local paths count once; attempt k follows the route stamped with end k - 1."""
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[1.0, 0.0], [2.0, 1.0]])
    paths = [(1.0, a), (1.1, a.copy()), (2.0, b), (12.0, a)]
    ends = [10.0, 20.0]
    assert [s.tolist() for s in distinct_segments(paths, 1, ends)] == [a.tolist(), b.tolist()]
    routes = [(10.0, a), (20.0, b)]
    assert route_followed(routes, 1, ends) is None
    assert route_followed(routes, 2, ends).tolist() == a.tolist()
    assert route_followed(routes, 3, ends + [30.0]).tolist() == b.tolist()


def test_sensed_region_clips_inf_drops_nan_and_closes_through_the_robot():
    """Beam ends: inf at the range, NaN dropped; a 180 degree sector runs through the robot."""
    angles = np.array([-math.pi / 2, 0.0, math.pi / 2, math.pi / 4])
    scan = Scan(0.0, angles, np.array([1.0, np.inf, 0.5, np.nan]), 1.5)
    pose = (2.0, 3.0, math.pi / 2)
    ends = beam_ends(pose, scan)
    np.testing.assert_allclose(ends, [[3.0, 3.0], [2.0, 4.5], [1.5, 3.0]], atol=1e-12)
    assert sensed_region(pose, scan, full_circle=True).shape == (3, 2)
    sector = sensed_region(pose, scan, full_circle=False)
    np.testing.assert_allclose(sector[0], [2.0, 3.0])
    assert sector.shape == (4, 2)


def test_outlines_are_thinned_within_the_tolerance():
    """Collinear beam ends along a wall go; corners and the robot's apex stay."""
    wall = np.column_stack([np.linspace(0.0, 2.0, 101), np.full(101, 1.0)])
    sector = np.vstack([[[1.0, 0.0]], wall])  # robot at (1, 0), a wall 1 m ahead
    thinned, = simplified_outlines([sector, sector[:2]])
    assert sorted(map(tuple, thinned.tolist())) == [(0.0, 1.0), (1.0, 0.0), (2.0, 1.0)]
    arc = 1.5 * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 360, endpoint=False)),
                                 np.sin(np.linspace(0, 2 * np.pi, 360, endpoint=False))])
    circle, = simplified_outlines([arc])
    assert len(circle) < 60
    assert shapely.hausdorff_distance(shapely.Polygon(circle),
                                      shapely.Polygon(arc)) <= OUTLINE_TOLERANCE_M


def test_frontier_search_choice_is_told_from_line_of_sight():
    """On the robot-goal ray or at the goal: line of sight; off it: the frontier search."""
    robot, goal = (0.0, 0.0), (10.0, 0.0)
    assert not chosen_by_search(robot, (1.5, 0.05), goal)
    assert not chosen_by_search(robot, (9.97, 0.02), goal)
    assert chosen_by_search(robot, (1.0, 1.1), goal)
    assert chosen_by_search(robot, (-1.5, 0.0), goal)  # behind the robot


def synthetic_recording(world):
    """Return a recording of two attempts (via a point, then straight), walls ignored."""
    start, goal = np.array(world.start[:2]), np.array(world.goal)
    via = np.array([6.0, 8.5])
    rec = Recording()
    leg = straight_odom(start, via, 0.0)
    t1 = leg[-1][0]
    leg += straight_odom(via, goal, t1)[1:]
    end1 = leg[-1][0]
    leg2 = straight_odom(start, goal, end1 + 0.1)
    rec.odom = leg + leg2
    rec.collisions = [0] * len(rec.odom)
    rec.statuses = [status(PlannerState.DRIVING, 1, 0.0, 0),
                    status(PlannerState.GOAL_REACHED, 1, end1, 2),
                    status(PlannerState.GOAL_REACHED, 2, leg2[-1][0], 1),
                    status(PlannerState.FINISHED, 2, leg2[-1][0], 1)]
    rec.projected_points = [(end1, np.array([via, goal])),
                            (leg2[-1][0], np.array([goal]))]
    rec.local_paths = [(0.0, np.array([start, via])), (t1, np.array([via, goal]))]
    rec.evolved_paths = [(end1, np.array([start, goal]))]
    angles = np.linspace(-math.pi, math.pi, 36, endpoint=False)
    rec.scans = [Scan(0.0, angles, np.full(36, np.inf), 1.5),
                 Scan(t1, angles, np.where(np.arange(36) < 3, 0.8, np.inf), 1.5)]
    potential = np.linspace(0.0, 1.0, 100).reshape(10, 10)
    potential[0, 0] = np.nan
    rec.local_fields = [LocalField(0.0, potential, 0.05, (8.5, 7.6)),
                        LocalField(t1, potential, 0.05, (5.7, 8.2))]
    return rec, end1, leg2[-1][0]


def test_assembled_results_match_the_schema_and_their_own_paths(two_walls):
    """The results dict validates and its measures are those of its own paths."""
    rec, end1, end2 = synthetic_recording(two_walls)
    outcomes = [AttemptOutcome(1, True, EndReason.GOAL), AttemptOutcome(2, True, EndReason.GOAL)]
    results = assemble_results(rec, two_walls, outcomes, [end1, end2], 0, 'explore', 100.0,
                               200.0)
    assert validate_results(results) == []
    first, second = results['attempts']
    for attempt in results['attempts']:
        assert attempt['path_length_m'] == path_length(np.array(attempt['path']))
        assert attempt['min_clearance_m'] == min_clearance(two_walls, np.array(attempt['path']))
    straight = np.linalg.norm(np.subtract(two_walls.start[:2], two_walls.goal))
    assert second['path_length_m'] == pytest.approx(straight, abs=1e-3)
    assert first['local_fields'] == 2 and second['local_fields'] == 1
    assert first['wall_time_s'] == pytest.approx(end1)
    assert second['sim_time_s'] == pytest.approx(end2 - end1)
    assert len(first['segments']) == 2 and 'route' not in first
    assert len(second['route']) == 2
    assert len(first['sensed_regions']) == 2
    exact = sensed_region((*two_walls.start[:2], 0.0), rec.scans[0], full_circle=True)
    outline = shapely.Polygon(first['sensed_regions'][0])
    assert shapely.hausdorff_distance(outline, shapely.Polygon(exact)) <= OUTLINE_TOLERANCE_M
    assert len(first['projected_points']) == 2
    assert 10.0 < results['shortest_path_m'] < results['global_hpf']['path_length_m']
    assert results['global_hpf']['path_length_m'] == path_length(
        np.array(results['global_hpf']['path']))
    example = results['local_field_example']
    # The second field aims at the goal itself; the first (start -> via, off the ray to the
    # goal) is the frontier search's choice and so the example.
    assert example['chosen_by_search'] and example['stamp_s'] == 0.0
    assert example['potential'][0][0] is None and example['potential'][9][9] == 1.0
    assert example['projected_point'] == pytest.approx([6.0, 8.5])


def test_failure_message_names_the_attempt_and_the_reason():
    """Every failed attempt and the attempts that never ran are named."""
    outcomes = [AttemptOutcome(1, True, EndReason.GOAL),
                AttemptOutcome(2, False, EndReason.UNREACHABLE, 'no frontier left')]
    message = failure_message(outcomes, 3)
    assert 'attempt 2 of 3 did not reach the goal' in message
    assert 'no frontier left' in message and 'attempts 3..3 did not run' in message
    assert failure_message(outcomes[:1], 1) == ''


def test_strikes_of_a_changing_world_are_kept_per_attempt_apart_from_contacts(two_walls):
    """The struck counts pair with odom as the contact counts do; a static world has none."""
    rec, end1, end2 = synthetic_recording(two_walls)
    outcomes = [AttemptOutcome(1, True, EndReason.GOAL), AttemptOutcome(2, True, EndReason.GOAL)]
    static = assemble_results(rec, two_walls, outcomes, [end1, end2], 0, 'explore', 1.0, 2.0)
    assert all('struck' not in attempt for attempt in static['attempts'])
    first = sum(stamp <= end1 for stamp, *_ in rec.odom)
    rec.struck = [min(i // 10, 2) for i in range(first)] + [0] * (len(rec.odom) - first - 1) + [1]
    results = assemble_results(rec, two_walls, outcomes, [end1, end2], 0, 'explore', 1.0, 2.0)
    assert validate_results(results) == []
    assert [a['struck'] for a in results['attempts']] == [2, 1]
    assert [a['collisions'] for a in results['attempts']] == [0, 0]


def test_a_world_whose_walls_come_and_go_is_measured_against_its_last_layout(two_walls):
    """A wall shuts the gap above the first wall from attempt 2 on: attempt 2's references."""
    from ehpf_ros.evaluation.worldgen import world_to_dict
    from ehpf_ros.world.model import parse_world
    data = world_to_dict(two_walls)
    data['attempt_walls'] = [{'wall': [5.5, 7.7, 5.5, 9.5], 'from_attempt': 2}]
    changing = parse_world(data)
    rec, end1, end2 = synthetic_recording(two_walls)
    outcomes = [AttemptOutcome(1, True, EndReason.GOAL), AttemptOutcome(2, True, EndReason.GOAL)]
    static = assemble_results(rec, two_walls, outcomes, [end1, end2], 0, 'explore', 1.0, 2.0)
    results = assemble_results(rec, changing, outcomes, [end1, end2], 0, 'explore', 1.0, 2.0)
    assert validate_results(results) == [] and 'reference_attempt' not in static
    assert results['reference_attempt'] == 2
    # two_walls has two ways of about the same length: round the first wall's upper end, and
    # with that shut, round its lower one.
    assert static['shortest_path'][1][1] > 7.5 and results['shortest_path'][1][1] < 5.0
    assert results['shortest_path_m'] > static['shortest_path_m']
    first, second = results['attempts']
    assert first['min_clearance_m'] == static['attempts'][0]['min_clearance_m']
    assert second['min_clearance_m'] == min_clearance(changing.layout(2),
                                                      np.array(second['path']))
