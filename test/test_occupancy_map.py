"""Tests of ehpf_ros.world.occupancy_map: map_server's cell values, the walls of the cells."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image
import pytest
import yaml

from ehpf_ros.evaluation.offline import drive_attempt, world_physics
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.world.grid import Grid, rasterise_segments
from ehpf_ros.world.model import load_world
from ehpf_ros.world.occupancy_map import (FREE, load_occupancy_map, MapError, OCCUPIED,
                                          occupied_rectangles, OccupancyMap, UNKNOWN, wall_strips)

ROOT = Path(__file__).resolve().parent.parent
MAP = {'image': 'map.png', 'resolution': 0.05, 'origin': [0.0, 0.0, 0.0], 'negate': 0,
       'occupied_thresh': 0.65, 'free_thresh': 0.196}


def write_map(folder: Path, pixels, image_mode='L', **keys) -> Path:
    """Write an image of ``pixels`` (image rows, top first) and its map YAML; return the YAML."""
    Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode=image_mode).save(folder / 'map.png')
    path = folder / 'map.yaml'
    path.write_text(yaml.safe_dump({**MAP, **keys}))
    return path


def test_trinary_cells_follow_the_thresholds(tmp_path):
    """Black is occupied, white free, 205 (occ 0.196, not below 0.196) and mid grey unknown."""
    cells = load_occupancy_map(write_map(tmp_path, [[0, 100, 205, 254, 255]])).cells
    assert cells.tolist() == [[OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE]]


def test_occupied_needs_occ_strictly_above_the_threshold(tmp_path):
    """Grey 89 has occ 0.651 (occupied at 0.65, not at 0.652); free needs occ below free_thresh."""
    path = write_map(tmp_path, [[89]], occupied_thresh=0.65)
    assert load_occupancy_map(path).cells[0, 0] == OCCUPIED
    path = write_map(tmp_path, [[89]], occupied_thresh=0.652)
    assert load_occupancy_map(path).cells[0, 0] == UNKNOWN
    path = write_map(tmp_path, [[89]], occupied_thresh=0.9, free_thresh=0.652)
    assert load_occupancy_map(path).cells[0, 0] == FREE


def test_negate_swaps_black_and_white(tmp_path):
    """With negate, white is occupied and black free; the thresholds keep their meaning."""
    cells = load_occupancy_map(write_map(tmp_path, [[0, 254, 100]], negate=1)).cells
    assert cells.tolist() == [[FREE, OCCUPIED, UNKNOWN]]


def test_trinary_averages_the_alpha_in(tmp_path):
    """A transparent black pixel stays occupied (shade 0); a transparent white one is unknown."""
    pixels = np.array([[[0, 0], [255, 0], [255, 255]]])
    cells = load_occupancy_map(write_map(tmp_path, pixels, 'LA')).cells
    # white, transparent: shade (3 * 255 + 0) / 4 / 255 = 0.75, occ 0.25: neither threshold
    assert cells.tolist() == [[OCCUPIED, UNKNOWN, FREE]]


def test_scale_mode_scales_between_the_thresholds_and_transparent_is_unknown(tmp_path):
    """Scale: occ between the thresholds maps linearly on 0..100; not opaque is unknown."""
    grey = round(255 * (1 - 0.4))  # occ 0.4 between free 0.2 and occupied 0.6: half way
    pixels = np.array([[[0, 255], [grey, 255], [255, 255], [0, 254]]])
    path = write_map(tmp_path, pixels, 'LA', mode='scale', free_thresh=0.2, occupied_thresh=0.6)
    occ = 1 - grey / 255
    expected = round((occ - 0.2) / (0.6 - 0.2) * 100)
    assert load_occupancy_map(path).cells.tolist() == [[OCCUPIED, expected, FREE, UNKNOWN]]
    assert expected == 50


def test_raw_mode_keeps_the_pixel_values_up_to_100(tmp_path):
    """Raw: the grey value itself is the cell value, above 100 unknown."""
    cells = load_occupancy_map(write_map(tmp_path, [[0, 37, 100, 101, 255]], mode='raw')).cells
    assert cells.tolist() == [[0, 37, 100, UNKNOWN, UNKNOWN]]


def test_rgb_pixels_count_their_mean(tmp_path):
    """A colour pixel's shade is the mean of red, green and blue."""
    pixels = np.array([[[0, 0, 30], [255, 255, 0], [255, 255, 255]]])  # shade 0.04, 0.67, 1
    cells = load_occupancy_map(write_map(tmp_path, pixels, 'RGB')).cells
    assert cells.tolist() == [[OCCUPIED, UNKNOWN, FREE]]


def test_image_row_zero_is_the_top_and_the_origin_the_lower_left(tmp_path):
    """The top-left pixel is the cell of the highest row; its wall sits at its cell's centre."""
    pixels = np.full((3, 4), 254)
    pixels[0, 0] = 0
    occupancy = load_occupancy_map(write_map(tmp_path, pixels, origin=[1.0, -2.0, 0.0]))
    assert occupancy.cells.shape == (3, 4) and occupancy.cells[2, 0] == OCCUPIED
    segments, half = wall_strips(occupancy)
    np.testing.assert_allclose(segments, [[1.025, -1.875, 1.025, -1.875]])
    assert half == pytest.approx(0.025)


def test_the_origin_yaw_turns_the_map_about_the_origin(tmp_path):
    """Yaw 90 deg: the map's x axis points along the world's y."""
    pixels = np.full((2, 3), 254)
    pixels[1, 2] = 0  # bottom row, last column: local centre (0.125, 0.025) at 0.05 m
    occupancy = load_occupancy_map(write_map(tmp_path, pixels, origin=[2.0, 3.0, math.pi / 2]))
    segments, _ = wall_strips(occupancy)
    np.testing.assert_allclose(segments, [[2.0 - 0.025, 3.125, 2.0 - 0.025, 3.125]], atol=1e-12)
    np.testing.assert_allclose(occupancy.corners()[2], [2.0 - 0.1, 3.15], atol=1e-12)


def test_a_known_map_gives_known_strips():
    """An L of walls and a 2 x 2 block: a strip per row of a wide part, per column of a tall."""
    occupied = np.zeros((6, 8), dtype=bool)  # rows up from the origin
    occupied[0, 0:8] = True  # a wall along the bottom, one cell thick
    occupied[1:6, 0] = True  # a wall up the left side, on top of it
    occupied[3:5, 4:6] = True  # a 2 x 2 block: two strips along x
    cells = np.where(occupied, OCCUPIED, FREE).astype(np.int8)
    segments, half = wall_strips(OccupancyMap(cells, 1.0, (0.0, 0.0, 0.0)))
    assert half == 0.5
    expected = {(0.5, 0.5, 7.5, 0.5), (0.5, 1.5, 0.5, 5.5),
                (4.5, 3.5, 5.5, 3.5), (4.5, 4.5, 5.5, 4.5)}
    assert {tuple(s) for s in segments.tolist()} == expected


def test_rectangles_cover_every_occupied_cell_exactly_once():
    """On a random map every True cell lies in one rectangle, and nothing else does."""
    rng = np.random.default_rng(3)
    occupied = rng.random((40, 50)) < 0.3
    occupied[10:20, 5:30] = True
    bottom, columns, height = occupied_rectangles(occupied)
    count = np.zeros(occupied.shape, dtype=int)
    for r, (c0, c1), h in zip(bottom, columns, height):
        count[r:r + h, c0:c1 + 1] += 1
    np.testing.assert_array_equal(count, occupied.astype(int))
    assert len(bottom) < occupied.sum()  # merged: fewer pieces than cells


def test_strips_drawn_back_at_the_cell_centres_are_the_occupied_cells():
    """Rasterised with their half-width, the strips mark exactly the occupied cells."""
    rng = np.random.default_rng(4)
    occupied = rng.random((30, 45)) < 0.25
    occupied[5:9, 3:40] = True
    occupied[2:28, 20:23] = True
    cells = np.where(occupied, OCCUPIED, FREE).astype(np.int8)
    occupancy = OccupancyMap(cells, 0.05, (-1.0, 2.0, 0.0))
    segments, half = wall_strips(occupancy)
    grid = Grid(0.05, (-1.0, 2.0), np.ones(occupied.shape, dtype=bool))
    np.testing.assert_array_equal(~rasterise_segments(grid, segments, half).free, occupied)


@pytest.mark.parametrize('keys, fragment', [
    ({'occupied_thresh': 0.1}, 'got free_thresh 0.196 and occupied_thresh 0.1'),
    ({'free_thresh': -0.1}, 'got free_thresh -0.1 and'),
    ({'occupied_thresh': 1.5}, 'and occupied_thresh 1.5'),
    ({'mode': 'colour'}, "'mode' must be one of"),
    ({'negate': 2}, "'negate' must be 0, 1"),
    ({'origin': [0.0, 0.0]}, "'origin' must be [x, y, yaw]"),
    ({'resolution': 0.0}, "'resolution' must be positive"),
    ({'resolution': 'fine'}, "'resolution' must be a finite number"),
    ({'image': 'absent.pgm'}, 'cannot read the map image'),
])
def test_invalid_map_yaml_is_refused_saying_why(tmp_path, keys, fragment):
    """Each invalid entry of a map YAML gives a MapError naming it."""
    with pytest.raises(MapError) as error:
        load_occupancy_map(write_map(tmp_path, [[0, 254]], **keys))
    assert fragment in str(error.value)


def test_a_map_yaml_without_a_key_is_refused(tmp_path):
    """A missing required key is named."""
    path = write_map(tmp_path, [[0]])
    data = yaml.safe_load(path.read_text())
    del data['free_thresh']
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(MapError, match=r"missing key\(s\) \['free_thresh'\]"):
        load_occupancy_map(path)


def test_an_image_that_is_no_image_is_refused(tmp_path):
    """A file that Pillow cannot read names the image."""
    path = write_map(tmp_path, [[0]])
    (tmp_path / 'map.png').write_text('P5 not really')
    with pytest.raises(MapError, match='map.png: cannot read the map image'):
        load_occupancy_map(path)


def test_shipped_office_map_is_what_its_tool_draws():
    """config/worlds/maps/office.* are tools/office_map.py's output."""
    result = subprocess.run([sys.executable, str(ROOT / 'tools' / 'office_map.py'), '--check'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.timeout(600)
def test_office_map_world_is_driven_to_the_goal_offline():
    """The 400 x 400 cell office: attempt 1 reaches the goal without a contact, clear of walls."""
    world = load_world('office')
    occupancy = load_occupancy_map(world.map_file)
    assert occupancy.cells.shape == (400, 400) and occupancy.resolution_m == 0.05
    shortest = shortest_path(world).length_m
    physics, lidar = world_physics(world)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=1))
    attempt = drive_attempt(navigator, physics, lidar, max_s=600.0)
    assert attempt.ended and attempt.contacts == 0
    assert np.hypot(*(physics.pose[:2] - world.goal)) < 0.5
    assert min_clearance(world, navigator.path.points) > 0.0
    assert navigator.path.length_m > shortest
