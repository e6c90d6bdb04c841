"""The sensed map: scans integrate into unknown / free / occupied cells; C-space masks; storage."""

import json
import math

import numpy as np
import pytest
from scipy import ndimage

from ehpf_ros.learning.sensed_map import CellState, Returns, SensedMap
from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import parse_world, point_segment_distance

RESOLUTION = 0.05  # [m/cell]


def make_world(walls, bounds=(0.0, 0.0, 6.0, 6.0), start=(1.0, 1.0, 0.0), goal=(5.0, 5.0)):
    """Build a small test world with the given interior walls."""
    return parse_world({
        'name': 'test', 'bounds': list(bounds), 'wall_thickness': 0.1,
        'walls': [list(w) for w in walls], 'robot': {'radius': 0.2},
        'start': list(start), 'goal': list(goal),
        'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360}})


def scan(world, sensed, xy):
    """Ray-cast the world's lidar analytically from ``xy`` into the map; return the hits."""
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    angles = beam_angles(world.sensor)
    ranges = cast_rays(np.asarray(xy, float), angles, walls, world.sensor.range_m)
    changed = sensed.add_scan(xy, angles, ranges, world.sensor.range_m)
    hit = np.isfinite(ranges)
    hits = np.column_stack([xy[0] + ranges[hit] * np.cos(angles[hit]),
                            xy[1] + ranges[hit] * np.sin(angles[hit])])
    return changed, hits


def test_scan_in_open_space_frees_the_disc_and_marks_nothing_occupied():
    world = make_world([])
    sensed = SensedMap.for_world(world, RESOLUTION)
    changed, hits = scan(world, sensed, (3.0, 3.0))
    assert len(hits) == 0
    counts = sensed.counts()
    disc_cells = math.pi * 1.5 ** 2 / RESOLUTION ** 2
    assert counts['occupied'] == 0
    assert changed == counts['free']
    assert abs(counts['free'] - disc_cells) / disc_cells < 0.03
    centres = sensed.grid.centres()
    radius = np.linalg.norm(centres - (3.0, 3.0), axis=-1)
    assert not np.any(sensed.free & (radius > 1.5))
    assert np.all(sensed.free[radius < 1.4])


def test_scan_marks_hits_occupied_and_leaves_space_behind_a_wall_unknown():
    world = make_world([(4.0, 1.0, 4.0, 5.0)])
    sensed = SensedMap.for_world(world, RESOLUTION)
    _, hits = scan(world, sensed, (3.0, 3.0))
    assert len(hits) > 50
    hit_cells = np.unique(sensed.grid.cell_of(hits), axis=0)
    assert np.all(sensed.state[hit_cells[:, 0], hit_cells[:, 1]] == CellState.OCCUPIED)
    assert sensed.counts()['occupied'] == len(hit_cells)
    # The hits lie on the wall's near face; nothing at or behind it is free.
    assert np.allclose(hits[:, 0], 3.95, atol=1e-9)
    centres = sensed.grid.centres()
    assert not np.any(sensed.free & (centres[..., 0] > 3.95))
    assert np.count_nonzero(sensed.free) > 2000


def test_a_second_identical_scan_changes_nothing_and_scan_order_does_not_matter():
    world = make_world([(4.0, 1.0, 4.0, 5.0), (1.0, 4.5, 3.0, 4.5)])
    a = SensedMap.for_world(world, RESOLUTION)
    b = SensedMap.for_world(world, RESOLUTION)
    first, _ = scan(world, a, (3.0, 3.0))
    again, _ = scan(world, a, (3.0, 3.0))
    scan(world, a, (2.0, 3.8))
    scan(world, b, (2.0, 3.8))
    scan(world, b, (3.0, 3.0))
    assert first > 0 and again == 0
    assert a == b


def test_merging_takes_the_newer_cell_and_without_times_occupied_wins():
    sensed = SensedMap.covering((0.0, 0.0, 0.25, 0.05), RESOLUTION)
    other = SensedMap.covering((0.0, 0.0, 0.25, 0.05), RESOLUTION)
    sensed.state[0] = [CellState.OCCUPIED, CellState.FREE, CellState.UNKNOWN,
                       CellState.OCCUPIED, CellState.FREE]
    other.state[0] = [CellState.FREE, CellState.UNKNOWN, CellState.FREE,
                      CellState.FREE, CellState.OCCUPIED]
    # Untimed in the first three cells; in the last two the other map saw them later, earlier.
    sensed.seen_s[0] = [np.nan, np.nan, np.nan, 5.0, 5.0]
    other.seen_s[0] = [np.nan, np.nan, np.nan, 7.0, 3.0]
    assert sensed.merge(other) == 2
    assert sensed.state[0].tolist() == [CellState.OCCUPIED, CellState.FREE, CellState.FREE,
                                        CellState.FREE, CellState.FREE]
    assert sensed.seen_s[0, 3:].tolist() == [7.0, 5.0]
    with pytest.raises(ValueError, match='cannot merge'):
        sensed.merge(SensedMap.covering((0.0, 0.0, 0.2, 0.05), RESOLUTION))


def test_a_wall_and_a_post_that_have_gone_are_forgotten_where_beams_pass_through_them():
    """Scanned with a wall and a post, then without: their cells become free, returns go."""
    there = make_world([(4.0, 1.0, 4.0, 5.0), (2.0, 4.2, 2.002, 4.2)])
    gone = make_world([])
    sensed = SensedMap.for_world(there, RESOLUTION)
    scan(there, sensed, (3.0, 3.0))
    scan(there, sensed, (2.6, 3.4))
    seen = sensed.occupied.copy()
    kept = len(sensed.returns)
    assert sensed.forgotten == 0
    scan(gone, sensed, (3.0, 3.0))
    scan(gone, sensed, (2.6, 3.4))
    centres = sensed.grid.centres()
    # Where the beams of the later scans reached beyond the returns by BEYOND_M (1.5 m range).
    within = np.linalg.norm(centres - (3.0, 3.0), axis=-1) < 1.5 - 0.2
    assert np.count_nonzero(seen & within) > 30
    assert not np.any(sensed.occupied & within)
    assert np.all(sensed.state[seen & within] == CellState.FREE)
    assert 0 < sensed.forgotten <= kept and len(sensed.returns) == kept - sensed.forgotten
    assert np.all(sensed.state_at(sensed.returns.points) == CellState.OCCUPIED)
    assert np.nanmax(sensed.seen_s) == 3.0  # the fourth scan, by scan order without stamps


def test_beams_grazing_a_wall_or_passing_posts_forget_nothing():
    """Driving along a wall and between posts, every return seen stays: nothing has gone."""
    posts = [(x, y, x + 0.002, y) for x in (1.5, 2.5, 3.5, 4.5) for y in (2.2, 3.8)]
    world = make_world([(0.8, 3.0, 5.2, 3.0)] + posts)
    sensed = SensedMap.for_world(world, RESOLUTION)
    union = np.zeros(sensed.grid.shape, dtype=bool)
    for x in np.arange(0.7, 5.3, 0.07):
        for y in (2.75, 3.25, 2.5):  # 0.2, 0.2 and 0.45 m off the wall's faces
            _, hits = scan(world, sensed, (x, y))
            cells = sensed.grid.cell_of(hits)
            cells = cells[sensed.grid.contains(cells)]
            union[cells[:, 0], cells[:, 1]] = True
    assert sensed.forgotten == 0
    assert np.array_equal(sensed.occupied, union)


def test_obstacle_distance_blocked_and_passable_around_one_occupied_cell():
    sensed = SensedMap.covering((0.0, 0.0, 3.0, 3.0), RESOLUTION)
    sensed.state[:] = CellState.FREE
    sensed.state[30, 30] = CellState.OCCUPIED  # centre (1.525, 1.525)
    distance = sensed.obstacle_distance()
    assert distance[30, 40] == pytest.approx(0.5)
    assert distance[0, 0] == pytest.approx(RESOLUTION / 2)  # the grid's edge counts
    blocked = sensed.blocked(0.2, 0.1)
    centres = sensed.grid.centres()
    near_cell = np.linalg.norm(centres - (1.525, 1.525), axis=-1) <= 0.3 + 1e-9
    near_edge = np.min(np.stack([centres[..., 0], 3.0 - centres[..., 0],
                                 centres[..., 1], 3.0 - centres[..., 1]]), axis=0) <= 0.3
    assert np.array_equal(blocked, near_cell | near_edge)
    assert np.array_equal(sensed.passable(0.2, 0.1, allow_unknown=False), ~blocked)
    sensed.state[10, 10] = CellState.UNKNOWN
    assert not sensed.passable(0.2, 0.1, allow_unknown=False)[10, 10]
    sensed.state[30, 50] = CellState.OCCUPIED  # written directly: the distances follow
    assert distance[30, 40] == pytest.approx(0.5)
    assert sensed.obstacle_distance()[30, 40] == pytest.approx(0.5)
    assert sensed.obstacle_distance()[30, 45] == pytest.approx(0.25)
    assert sensed.distance_at(np.array([[2.275, 1.525]]))[0] == pytest.approx(0.25)
    assert sensed.passable(0.2, 0.1, allow_unknown=True)[10, 10]


def test_distance_at_measures_to_the_returns_and_blocked_cells_agree_with_it():
    """The returns, not their cells' centres; the cells' transform within half a diagonal."""
    world = make_world([(4.0, 1.0, 4.0, 5.0), (1.0, 4.5, 3.0, 4.5)])
    sensed = SensedMap.for_world(world, RESOLUTION)
    scan(world, sensed, (3.0, 3.0))
    returns = sensed.returns.points
    (xmin, ymin), (rows, cols) = sensed.grid.origin, sensed.grid.shape
    xmax, ymax = xmin + cols * RESOLUTION, ymin + rows * RESOLUTION
    points = np.random.default_rng(0).uniform(xmin, xmax, size=(2000, 2))
    edge = np.min([points[:, 0] - xmin, xmax - points[:, 0], points[:, 1] - ymin,
                   ymax - points[:, 1]], axis=0)
    nearest = np.min(np.linalg.norm(points[:, None] - returns[None], axis=-1), axis=1)
    assert np.allclose(sensed.distance_at(points), np.minimum(edge, nearest))
    # The wall face seen is x = 3.95 near y = 3: the returns lie on it, their cells' centres not.
    beside = sensed.grid.centre_of(np.array([[60, c] for c in range(62, 78)] + [[50, 70]]))
    face = point_segment_distance(beside, np.array([[3.95, 1.0, 3.95, 5.0]])).min(axis=1)
    assert np.all(np.abs(sensed.distance_at(beside) - face) < 0.005)
    centres = sensed.grid.centres().reshape(-1, 2)
    exact = sensed.distance_at(centres).reshape(sensed.grid.shape)
    apart = exact - sensed.obstacle_distance()
    assert np.abs(apart).max() <= RESOLUTION * math.sqrt(0.5) + 1e-9
    assert apart.max() > RESOLUTION / 4  # the centres do lie off the returns
    for margin in (0.0, 0.06, 0.1, 0.1234):
        assert np.array_equal(sensed.blocked(0.2, margin), exact <= 0.2 + margin)


def test_a_return_added_to_an_occupied_cell_is_measured_at_once():
    """The distances follow the returns kept, not only the occupied cells; bare cells' centres."""
    sensed = SensedMap.covering((0.0, 0.0, 3.0, 3.0), RESOLUTION)
    sensed.state[:] = CellState.FREE
    sensed.state[30, 30] = CellState.OCCUPIED  # [1.5, 1.55] x [1.5, 1.55], centre 1.525
    probe = np.array([[1.0, 1.525]])
    assert sensed.distance_at(probe)[0] == pytest.approx(0.525)  # no return in it: its centre
    far, near = np.array([1.545, 1.525]), np.array([1.505, 1.525])
    sensed.returns.add(far[None])
    occupied = sensed.occupied.copy()
    assert sensed.distance_at(probe)[0] == pytest.approx(0.545)
    sensed.returns.add(near[None])
    assert np.array_equal(sensed.occupied, occupied)  # no cell changed
    assert sensed.distance_at(probe)[0] == pytest.approx(0.505)
    sensed.returns.remove(np.all(sensed.returns.points == near, axis=1))
    assert sensed.distance_at(probe)[0] == pytest.approx(0.545)


def test_near_occupied_is_the_distance_transform_below_a_threshold():
    world = make_world([(4.0, 1.0, 4.0, 5.0), (1.0, 4.5, 3.0, 4.5)])
    sensed = SensedMap.for_world(world, RESOLUTION)
    scan(world, sensed, (3.0, 3.0))
    sensed.state[0, 0] = CellState.OCCUPIED  # a disk stamped beyond the grid's edge
    distance = RESOLUTION * ndimage.distance_transform_edt(~sensed.occupied)
    # A cell or two, or the root of five cells, away: exactly on the threshold, not nearer.
    for distance_m in (0.0, RESOLUTION, 2 * RESOLUTION, math.sqrt(5) * RESOLUTION, 0.1193):
        near = sensed.near_occupied(distance_m)
        assert np.array_equal(near, distance < distance_m)
    assert np.count_nonzero(sensed.near_occupied(RESOLUTION)) == np.count_nonzero(
        sensed.occupied)


def test_serialisation_round_trip_through_json_and_bad_data_is_refused():
    world = make_world([(4.0, 1.0, 4.0, 5.0)])
    sensed = SensedMap.for_world(world, RESOLUTION)
    scan(world, sensed, (3.0, 3.0))
    data = json.loads(json.dumps(sensed.to_dict()))
    back = SensedMap.from_dict(data)
    assert back == sensed and back is not sensed
    assert back.counts() == sensed.counts()
    assert len(data['state']) < sensed.state.size / 10  # compressed
    for key, value, message in (('state', 'not base64!', 'malformed'),
                                ('shape', [5, 5], 'holds'),
                                ('encoding', 'raw', 'encoding'),
                                ('resolution', -1.0, 'invalid')):
        with pytest.raises(ValueError, match=message):
            SensedMap.from_dict({**data, key: value})
    with pytest.raises(ValueError, match='malformed'):
        SensedMap.from_dict({k: v for k, v in data.items() if k != 'origin'})


def test_the_times_and_returns_survive_the_round_trip_and_old_maps_load_without_them():
    world = make_world([(4.0, 1.0, 4.0, 5.0)])
    sensed = SensedMap.for_world(world, RESOLUTION)
    sensed.add_scan((3.0, 3.0), beam_angles(world.sensor), np.full(360, 1.0), 1.5, 12.5)
    data = json.loads(json.dumps(sensed.to_dict()))
    back = SensedMap.from_dict(data)
    assert np.array_equal(back.seen_s, sensed.seen_s, equal_nan=True)
    assert np.array_equal(back.returns.points, sensed.returns.points)
    assert np.nanmax(back.seen_s) == 12.5 and len(back.returns) > 0
    old = SensedMap.from_dict({k: v for k, v in data.items()
                               if k not in ('seen_s', 'seen_encoding', 'returns',
                                            'returns_encoding')})
    assert old == sensed and np.all(np.isnan(old.seen_s)) and len(old.returns) == 0
    for key, value, message in (('seen_s', data['state'], 'holds'),
                                ('seen_encoding', 'raw', 'encoding'),
                                ('returns', 'not base64!', 'decode')):
        with pytest.raises(ValueError, match=message):
            SensedMap.from_dict({**data, key: value})


def test_copy_is_independent_and_state_at_reads_outside_as_occupied():
    sensed = SensedMap.covering((0.0, 0.0, 1.0, 1.0), RESOLUTION)
    twin = sensed.copy()
    twin.state[2, 3] = CellState.FREE
    assert sensed.state[2, 3] == CellState.UNKNOWN and sensed != twin
    values = twin.state_at(np.array([[0.175, 0.125], [-0.1, 0.5], [0.5, 0.5]]))
    assert values.tolist() == [CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN]


def test_returns_keep_one_point_per_small_cell_in_the_order_seen():
    """The same wall seen twice is kept once; new points are added in order."""
    wall = np.stack([np.linspace(0.0, 1.0, 41), np.zeros(41)], axis=1)  # 2.5 cm apart
    memory = Returns()
    memory.add(wall)
    assert len(memory) == 41
    memory.add(wall + 0.001)
    assert len(memory) == 41 and memory.points == pytest.approx(wall)
    memory.add(np.zeros((0, 2)))
    memory.add([[5.0, 5.0]])
    assert len(memory) == 42 and memory.points[-1] == pytest.approx((5.0, 5.0))
    rng = np.random.default_rng(5)
    overlapping = Returns()
    for k in range(6):
        overlapping.add(rng.uniform(0.0, 0.3, (200, 2)) + 0.1 * k)
    cells = np.floor(overlapping.points / overlapping.resolution_m).astype(int)
    assert len(np.unique(cells, axis=0)) == len(overlapping) < 6 * 200


def test_the_map_keeps_the_returns_of_its_scans_through_merge_and_copy():
    """Every return of a scan lies in an occupied cell and is kept once, to the millimetre."""
    world = make_world([(4.0, 1.0, 4.0, 5.0), (1.0, 4.5, 3.0, 4.5)])
    sensed = SensedMap.for_world(world, RESOLUTION)
    _, hits = scan(world, sensed, (3.0, 3.0))
    kept = len(sensed.returns)
    assert 0 < kept <= len(hits)
    assert np.min(np.linalg.norm(sensed.returns.points[:, None] - hits[None], axis=-1),
                  axis=1).max() < 1e-9  # the returns themselves, not cell centres
    assert np.all(sensed.state_at(sensed.returns.points) == CellState.OCCUPIED)
    scan(world, sensed, (3.0, 3.0))
    assert len(sensed.returns) == kept  # the same scan again adds nothing
    other = SensedMap.for_world(world, RESOLUTION)
    scan(world, other, (2.0, 3.8))
    twin = sensed.copy()
    twin.merge(other)
    assert len(sensed.returns) == kept  # the copy is independent
    assert kept < len(twin.returns) <= kept + len(other.returns)
