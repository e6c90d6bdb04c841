"""Random evaluation worlds: deterministic, valid, solvable, true to their kind; YAML trip."""

import dataclasses
import math

import numpy as np
import pytest

from ehpf_ros.shortest_path import shortest_path
from ehpf_ros.world import load_world, parse_world
from ehpf_ros.worldgen import (evaluation_suite, KINDS, MIN_GAP_M, POSE_MARGIN_M, random_world,
                               world_to_dict, write_world)

SUITE = evaluation_suite(24, seed=0)


def straight_line(world):
    """Return the start-goal distance [m]."""
    return math.dist(world.start[:2], world.goal)


def of_kind(kind):
    """Return the suite's worlds of one kind."""
    return [w for w in SUITE if w.name.startswith(kind + '_')]


def test_same_seed_same_world_other_seed_other_world():
    """A world is a pure function of (seed, kind); seeds and kinds give different worlds."""
    for kind in KINDS:
        assert random_world(5, kind) == random_world(5, kind)
        assert random_world(5, kind).walls != random_world(6, kind).walls
    assert evaluation_suite(4, seed=1) == evaluation_suite(4, seed=1)
    assert evaluation_suite(4, seed=1)[0].walls != evaluation_suite(4, seed=2)[0].walls


def test_suite_mixes_every_kind_evenly():
    """24 worlds hold 6 of each kind, each named after its kind and seed."""
    names = [w.name for w in SUITE]
    assert len(set(names)) == 24
    for kind in KINDS:
        assert len(of_kind(kind)) == 6


def test_worlds_are_valid_and_leave_room_round_start_and_goal():
    """Each world re-validates, fills a 10 m box, keeps start and goal clear, uses the sensor."""
    for world in SUITE:
        again = parse_world(world_to_dict(world), source=world.source)
        assert again == world
        assert world.bounds == (0.0, 0.0, 10.0, 10.0)
        clearance = world.clearance(np.array([world.start[:2], world.goal]))
        assert clearance.min() >= world.robot_radius_m + POSE_MARGIN_M
        assert straight_line(world) > 4.0
        assert world.sensor.range_m == 1.5 and world.sensor.beams == 360
        assert world.sensor.full_circle


def test_every_world_is_solvable_and_clutter_and_traps_block_the_line_of_sight():
    """Every goal is reachable; clutter and trap worlds shut the straight line."""
    for world in SUITE:
        length = shortest_path(world).length_m
        assert length >= straight_line(world) - 1e-9
        if world.name.startswith(('clutter_', 'trap_', 'gaps_')):
            assert length > straight_line(world) + 0.01, world.name


def test_trap_is_a_u_on_the_line_of_sight_open_towards_the_start():
    """The first three trap walls form a U whose back crosses the line of sight, mouth to start."""
    for world in of_kind('trap'):
        back, arm_a, arm_b = (np.array(w) for w in world.walls[:3])
        start, goal = np.array(world.start[:2]), np.array(world.goal)
        # Each arm starts at an end of the back wall and runs perpendicular to it.
        np.testing.assert_allclose(arm_a[2:], back[:2], atol=1e-9)
        np.testing.assert_allclose(arm_b[2:], back[2:], atol=1e-9)
        assert np.dot(arm_a[2:] - arm_a[:2], back[2:] - back[:2]) == pytest.approx(0, abs=1e-6)
        # The back wall crosses the segment from start to goal ...
        along, offsets = back[2:] - back[:2], np.array([start, goal]) - back[:2]
        side = along[0] * offsets[:, 1] - along[1] * offsets[:, 0]
        assert side[0] * side[1] < 0
        # ... and the arms point from the back wall towards the start: the mouth faces it.
        mouth = arm_a[:2] - arm_a[2:]
        assert np.dot(mouth, start - back[:2]) > 0 and np.dot(mouth, goal - back[:2]) < 0


def test_gaps_are_wide_enough_and_off_the_line_of_sight():
    """One wall from border to border, split by 1 or 2 gaps of at least 2 r + t + 0.15 m."""
    for world in of_kind('gaps'):
        walls = np.array(world.walls)
        # All pieces lie on one horizontal or vertical line.
        horizontal = np.allclose(walls[:, [1, 3]], walls[0, 1])
        axis = 0 if horizontal else 1
        if not horizontal:
            assert np.allclose(walls[:, [0, 2]], walls[0, 0])
        ends = np.sort(walls[:, [axis, axis + 2]], axis=1)
        ends = ends[np.argsort(ends[:, 0])]
        assert ends[0, 0] == 0.0 and ends[-1, 1] == 10.0
        gaps = ends[1:, 0] - ends[:-1, 1]
        assert 1 <= len(gaps) <= 2
        assert gaps.min() >= MIN_GAP_M
        assert MIN_GAP_M == pytest.approx(2 * world.robot_radius_m + world.wall_thickness_m
                                          + 0.15)
        # The straight line meets the wall, not a gap.
        start, goal = np.array(world.start[:2]), np.array(world.goal)
        line = walls[0, 1 - axis] if horizontal else walls[0, 0]
        t = (line - start[1 - axis]) / (goal[1 - axis] - start[1 - axis])
        crossing = start[axis] + t * (goal[axis] - start[axis])
        assert np.all((crossing < ends[1:, 0] - 0.5) | (crossing > ends[:-1, 1] + 0.5))


def test_rooms_are_labelled_and_start_and_goal_lie_in_different_rooms():
    """A 2 x 2 or 3 x 3 grid of named rooms; start and goal are in opposite corner rooms."""
    for world in of_kind('rooms'):
        assert len(world.rooms) in (4, 9)

        def room_of(x, y):
            return [r.name for r in world.rooms
                    if r.rect[0] <= x <= r.rect[2] and r.rect[1] <= y <= r.rect[3]]
        start_room, goal_room = room_of(*world.start[:2]), room_of(*world.goal)
        assert len(start_room) == 1 and len(goal_room) == 1
        assert start_room != goal_room


def test_yaml_round_trip_reads_back_equal(tmp_path):
    """write_world then load_world gives the same world, but for the file it came from."""
    for world in SUITE[:len(KINDS)]:
        path = write_world(world, tmp_path / f'{world.name}.yaml')
        loaded = load_world(path)
        assert loaded.source == str(path)
        assert dataclasses.replace(loaded, source=world.source) == world


def test_sensor_is_configurable_and_unknown_kind_is_refused():
    """A house-like 3 m semicircle sensor goes into the world; an unknown kind raises."""
    world = random_world(0, 'trap', sensor={'range': 3.0, 'fov_deg': 180, 'beams': 181})
    assert world.sensor.range_m == 3.0 and world.sensor.beams == 181
    assert world.sensor.fov_rad == pytest.approx(math.pi)
    with pytest.raises(ValueError, match='unknown world kind'):
        random_world(0, 'maze')
