"""Random evaluation worlds: deterministic, valid, solvable, true to their kind; YAML trip."""

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ehpf_ros.evaluation.shortest_path import segment_segment_distance, shortest_path
from ehpf_ros.evaluation.world_layouts import (DOOR_WIDTH_M, MAZE_CELLS, MAZE_LOOPS, min_gap_m,
                                               POSE_MARGIN_M, POST_DIAMETER_M)
from ehpf_ros.evaluation.worldgen import (BACKSLIDE_FAMILIES, backslide_suite, evaluation_suite,
                                          FOVS_DEG, kind_of, KINDS, MIN_GAP_M, RADIUS_RANGE_M,
                                          random_world, sensor_for, SENSOR_RANGE_M, world_to_dict,
                                          write_world)
from ehpf_ros.sim.physics import beam_increment
from ehpf_ros.world.model import load_world, parse_world, point_segment_distance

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


def test_a_world_with_posts_and_a_map_round_trips(tmp_path):
    """The office's circles and map are written out and read back to the same walls."""
    world = load_world('office')
    loaded = load_world(write_world(world, tmp_path / 'office.yaml'))
    assert loaded.circles == world.circles and loaded.map_walls == world.map_walls
    assert Path(loaded.map_file).resolve() == Path(world.map_file).resolve()
    assert dataclasses.replace(loaded, source=world.source, map_file=world.map_file) == world


def test_sensor_is_configurable_and_unknown_kind_is_refused():
    """A house-like 3 m semicircle sensor goes into the world; an unknown kind raises."""
    world = random_world(0, 'trap', sensor={'range': 3.0, 'fov_deg': 180, 'beams': 181})
    assert world.sensor.range_m == 3.0 and world.sensor.beams == 181
    assert world.sensor.fov_rad == pytest.approx(math.pi)
    with pytest.raises(ValueError, match='unknown world kind'):
        random_world(0, 'castle')


# --- the backslide suite: new families, robot radii and sensors ------------------------------

BACKSLIDE = backslide_suite(60, seed=0)
CLASSIC_FINGERPRINT = 'de92a16cc2fbe5cf12b9032e730cb0a221bd60fcc2bbbac95a3cba5919615d50'


def of_family(family):
    """Return the backslide suite's worlds of one family."""
    return [w for w in BACKSLIDE if kind_of(w.name) == family]


def wall_pairs(world):
    """Return every pair of interior walls as two (P, 4) arrays."""
    walls = np.array(world.walls)
    i, j = np.triu_indices(len(walls), k=1)
    return walls[i], walls[j]


def cross(a, b):
    """Return whether two segments x1, y1, x2, y2 cross, each end clear of the other's line."""
    def side(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    return (side(b[:2], b[2:], a[:2]) * side(b[:2], b[2:], a[2:]) < 0
            and side(a[:2], a[2:], b[:2]) * side(a[:2], a[2:], b[2:]) < 0)


def line_gaps(pieces, axis):
    """Return the gaps between wall pieces lying on one line, along ``axis`` (0 x, 1 y)."""
    ends = np.sort(np.asarray(pieces)[:, [axis, axis + 2]], axis=1)
    ends = ends[np.argsort(ends[:, 0])]
    return ends[1:, 0] - ends[:-1, 1]


def test_classic_suite_is_the_worlds_it_always_was():
    """The classic mix draws the very worlds earlier tables were measured on, seed 0 and 1."""
    worlds = evaluation_suite(24, seed=0) + evaluation_suite(12, seed=1)
    text = json.dumps([world_to_dict(w) for w in worlds], sort_keys=True)
    assert hashlib.sha256(text.encode()).hexdigest() == CLASSIC_FINGERPRINT


def test_backslide_suite_is_deterministic_and_depends_on_its_seed():
    """The same (n, seed) gives equal worlds; another seed other layouts and robots."""
    assert backslide_suite(12, seed=3) == backslide_suite(12, seed=3)
    assert backslide_suite(12, seed=0) == BACKSLIDE[:12]
    other = backslide_suite(12, seed=4)
    assert all(a.walls != b.walls for a, b in zip(BACKSLIDE[:12], other))
    assert [w.robot_radius_m for w in other] != [w.robot_radius_m for w in BACKSLIDE[:12]]


def test_backslide_suite_cycles_families_and_names_carry_family_radius_fov_index():
    """World i is of family i mod 6 and is named <family>_r<cm>_fov<deg>_<i>."""
    assert len(BACKSLIDE) == 60
    for i, world in enumerate(BACKSLIDE):
        family = BACKSLIDE_FAMILIES[i % len(BACKSLIDE_FAMILIES)]
        fov = round(math.degrees(world.sensor.fov_rad))
        assert world.name == f'{family}_r{round(world.robot_radius_m * 100)}_fov{fov}_{i}'
        assert kind_of(world.name) == family
    assert len({w.name for w in BACKSLIDE}) == 60
    assert set(BACKSLIDE_FAMILIES) >= {'crossing', 'posts', 'rooms', 'trap'}


def test_backslide_suite_covers_every_sensor_and_the_radius_range_in_every_family():
    """Each family meets 180, 270 and 360 degrees, radii in both end quarters of 0.15 .. 0.3 m."""
    low, high = RADIUS_RANGE_M
    assert (low, high) == (0.15, 0.30)
    band = (high - low) / 4 + 0.005  # a quarter of the range, and the rounding to centimetres
    for family in BACKSLIDE_FAMILIES:
        worlds = of_family(family)
        fovs = {round(math.degrees(w.sensor.fov_rad)) for w in worlds}
        assert fovs == set(FOVS_DEG) == {180, 270, 360}, family
        radii = [w.robot_radius_m for w in worlds]
        assert min(radii) <= low + band and max(radii) >= high - band, family
    for world in BACKSLIDE:
        assert low <= world.robot_radius_m <= high
        assert SENSOR_RANGE_M[0] <= world.sensor.range_m <= SENSOR_RANGE_M[1]
        assert math.degrees(beam_increment(world.sensor)) == pytest.approx(1.0)
        assert world.sensor.full_circle == math.isclose(world.sensor.fov_rad, 2 * math.pi)


def test_sensor_for_spaces_the_beams_one_degree_apart():
    """A partial field of view has both edge beams, a full circle does not repeat its first."""
    assert sensor_for(180, 2.0) == {'range': 2.0, 'fov_deg': 180, 'beams': 181}
    assert sensor_for(270, 1.5)['beams'] == 271
    assert sensor_for(360, 3.0)['beams'] == 360


def test_backslide_worlds_are_solvable_valid_and_keep_poses_clear_for_their_radius():
    """Every goal is reachable by its disk; start and goal keep the margin beyond that radius."""
    for world in BACKSLIDE:
        assert parse_world(world_to_dict(world), source=world.source) == world
        assert shortest_path(world).length_m >= straight_line(world) - 1e-9
        clearance = world.clearance(np.array([world.start[:2], world.goal]))
        assert clearance.min() >= world.robot_radius_m + POSE_MARGIN_M, world.name


def test_backslide_world_files_read_back_equal(tmp_path):
    """write_world then load_world gives the same world for one world of every family."""
    for world in BACKSLIDE[:len(BACKSLIDE_FAMILIES)]:
        loaded = load_world(write_world(world, tmp_path / f'{world.name}.yaml'))
        assert dataclasses.replace(loaded, source=world.source) == world


def test_crossing_walls_cross_and_meet_and_one_shuts_the_line_of_sight():
    """4 to 7 walls; at least one X crossing and one more meeting (T or V); wall 0 on the sight."""
    for world in of_family('crossing'):
        assert 4 <= len(world.walls) <= 7
        a, b = wall_pairs(world)
        crossing = [cross(p, q) for p, q in zip(a, b)]
        distance = np.diag(segment_segment_distance(a, b))
        assert sum(crossing) >= 1, world.name
        # Capsules that touch or overlap: their centre lines are within one thickness.
        assert np.sum(distance <= world.wall_thickness_m) >= 2, world.name
        sight = np.array([*world.start[:2], *world.goal])
        assert cross(np.array(world.walls[0]), sight)
        assert shortest_path(world).length_m > straight_line(world) + 0.01


def test_posts_are_round_and_their_passages_go_down_to_two_radii_and_five_centimetres():
    """Posts are 0.15 m discs; the narrowest passage is 2 r + 0.05 m (to 1 cm); some are wide."""
    for world in of_family('posts'):
        assert world.wall_thickness_m == POST_DIAMETER_M == 0.15
        walls = np.array(world.walls)
        lengths = np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1])
        assert np.all((lengths > 0) & (lengths <= 0.003))
        assert len(walls) >= 20
        a, b = wall_pairs(world)
        between_posts = np.diag(segment_segment_distance(a, b)) - world.wall_thickness_m
        to_border = (point_segment_distance(walls[:, :2], world.bound_segments()).min()
                     - world.wall_thickness_m)
        narrowest = 2 * world.robot_radius_m + 0.05
        assert between_posts.min() >= narrowest, world.name
        assert between_posts.min() <= narrowest + 0.01, world.name
        assert to_border >= narrowest, world.name
        # Some passage is wider: the disk passes with 0.15 m to spare on either side.
        shortest_path(world, extra_clearance_m=0.15)


def test_zigzag_baffles_alternate_sides_and_leave_openings_for_the_radius():
    """2 to 4 baffles, each from the border, alternately from opposite sides, openings >= gap."""
    for world in of_family('zigzag'):
        walls = np.array(world.walls)
        assert 2 <= len(walls) <= 4
        on_border = np.isin(walls, (0.0, 10.0))
        assert np.all(on_border.sum(axis=1) == 1), world.name
        sides = walls[on_border]
        assert np.all(sides[1:] != sides[:-1])
        # An opening is what the free end leaves to the far border along the baffle.
        axis = int(np.argmax(on_border, axis=1)[0]) % 2
        free_end = np.where(on_border[:, axis], walls[:, axis + 2], walls[:, axis])
        openings = np.minimum(free_end, 10.0 - free_end)
        assert openings.min() >= min_gap_m(world.robot_radius_m), world.name
        assert shortest_path(world).length_m > straight_line(world) + 1.0


def test_far_door_is_single_wide_enough_and_far_off_the_line_of_sight():
    """One wall across the map, one door at least 3 m from where the straight line meets it."""
    for world in of_family('far_door'):
        walls = np.array(world.walls)
        assert len(walls) == 2
        horizontal = np.allclose(walls[:, [1, 3]], walls[0, 1])
        axis = 0 if horizontal else 1
        gaps = line_gaps(walls, axis)
        assert len(gaps) == 1 and gaps[0] >= min_gap_m(world.robot_radius_m)
        ends = np.sort(walls[:, [axis, axis + 2]], axis=1)
        door = (ends[:, 1].min() + ends[:, 0].max()) / 2
        start, goal = np.array(world.start[:2]), np.array(world.goal)
        line = walls[0, 1 - axis]
        t = (line - start[1 - axis]) / (goal[1 - axis] - start[1 - axis])
        crossing = start[axis] + t * (goal[axis] - start[axis])
        assert abs(door - crossing) >= 3.0, world.name


def test_mazes_are_perfect_mazes_with_a_few_loops_from_corner_to_corner():
    """
    Cells n x n (4 to 6) on the grid lines; the walls leave n^2 - 1 openings plus 0 to 3 loops.

    A perfect maze of n x n cells opens exactly n^2 - 1 of its 2 n (n - 1) inner walls (a tree
    of the cells); MAZE_LOOPS more are opened at most. Start and goal lie at the centres of two
    opposite corner cells.
    """
    for seed in range(10):
        world = random_world(seed, 'maze', sensor_for(270, 2.5), 0.25)
        walls = np.array(world.walls)
        lengths = np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1])
        fits = [n for n in range(MAZE_CELLS[0], MAZE_CELLS[1] + 1)
                if np.allclose(np.round(walls * n / 10.0), walls * n / 10.0, atol=0.001)]
        assert fits, world.name
        n = fits[-1]
        cell = 10.0 / n
        assert np.all((walls[:, 0] == walls[:, 2]) | (walls[:, 1] == walls[:, 3]))  # on lines
        standing = int(round(lengths.sum() / cell))
        loops = 2 * n * (n - 1) - (n * n - 1) - standing
        assert 0 <= loops <= MAZE_LOOPS, world.name
        corners = (cell / 2, 10.0 - cell / 2)
        for xy in (world.start[:2], world.goal):
            off = [min(abs(v - c) for c in corners) for v in xy]
            assert off == pytest.approx([0.0, 0.0], abs=0.001)
        assert math.dist(world.start[:2], world.goal) == pytest.approx(
            math.sqrt(2) * (10.0 - cell), abs=0.01)


def test_doors_widen_with_the_radius():
    """Every door of a rooms world is wider than the default one by the robot's extra diameter."""
    for world in of_family('rooms'):
        walls = np.array(world.walls)
        least = DOOR_WIDTH_M[0] + 2 * (world.robot_radius_m - 0.2) - 1e-3
        doors = []
        for axis, fixed in ((1, 0), (0, 1)):  # vertical walls run along y, horizontal along x
            on_line = walls[np.isclose(walls[:, fixed], walls[:, fixed + 2])]
            for value in np.unique(on_line[:, fixed]):
                gaps = line_gaps(on_line[on_line[:, fixed] == value], axis)
                doors += list(gaps[gaps > 0.01])
        assert doors and min(doors) >= least, world.name
