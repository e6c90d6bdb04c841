"""World files: the shipped worlds load, and each kind of invalid file is refused clearly."""

import copy
import math

import numpy as np
from PIL import Image
import pytest
import yaml

from ehpf_ros.world.model import available_worlds, load_world, parse_world, Sensor, WorldError

TWO_WALLS = {
    'name': 'two_walls', 'bounds': [0.0, 0.0, 10.0, 9.5], 'wall_thickness': 0.1,
    'walls': [[8.00, 4.77, 5.54, 7.67], [2.95, 0.76, 0.75, 3.36]], 'robot': {'radius': 0.2},
    'start': [8.75, 7.9, 42.0], 'goal': [1.01, 1.35],
    'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360},
}


def test_two_walls_is_the_papers_scenario():
    """two_walls gives the paper's numbers, with the yaw in radians."""
    world = load_world('two_walls')
    assert world.start == pytest.approx((8.75, 7.9, math.radians(42.0)))
    assert world.goal == pytest.approx((1.01, 1.35))
    lengths = [math.hypot(x2 - x1, y2 - y1) for x1, y1, x2, y2 in world.walls]
    assert lengths == pytest.approx([3.8, 3.4], abs=0.01)
    assert world.sensor.range_m == 1.5 and world.sensor.beams == 360
    assert world.sensor.full_circle
    assert world.segments().shape == (6, 4)


def test_house_is_the_second_scenario():
    """The house has five or more rooms in about 12 m x 8 m, a 3 m semicircle sensor."""
    world = load_world('house')
    assert len(world.rooms) >= 5
    names = {room.name for room in world.rooms}
    assert {'room_1', 'kitchen'} <= names
    xmin, ymin, xmax, ymax = world.bounds
    assert (xmax - xmin, ymax - ymin) == pytest.approx((12.0, 8.0))
    assert world.sensor.range_m == 3.0
    assert world.sensor.fov_rad == pytest.approx(math.pi)
    assert not world.sensor.full_circle

    def room_of(x, y):
        return [r.name for r in world.rooms
                if r.rect[0] <= x <= r.rect[2] and r.rect[1] <= y <= r.rect[3]]
    assert room_of(*world.start[:2]) == ['room_1']
    assert room_of(*world.goal) == ['kitchen']


def test_every_shipped_world_loads_by_name_and_by_path():
    """Each file under config/worlds loads by its name and by its path to the same world."""
    names = available_worlds()
    assert {'two_walls', 'house'} <= set(names)
    for name in names:
        by_name = load_world(name)
        assert load_world(by_name.source) == by_name


def test_world_is_immutable():
    """A loaded world cannot be changed by accident."""
    world = load_world('two_walls')
    with pytest.raises(AttributeError):
        world.goal = (0.0, 0.0)


def test_clearance_is_distance_to_wall_surface():
    """Clearance is measured to the wall's surface: centre-line distance minus half thickness."""
    world = load_world('two_walls')
    assert world.clearance(np.array([5.0, 0.5]))[0] == pytest.approx(0.45)


def _refused(data, *fragments):
    with pytest.raises(WorldError) as error:
        parse_world(data, source='bad.yaml')
    message = str(error.value)
    assert 'bad.yaml' in message
    for fragment in fragments:
        assert fragment in message, message
    return message


def _with(path, value):
    data = copy.deepcopy(TWO_WALLS)
    *parents, last = path
    target = data
    for key in parents:
        target = target[key]
    if value is _DELETE:
        del target[last]
    else:
        target[last] = value
    return data


_DELETE = object()


def test_valid_mapping_parses():
    """The reference mapping itself is valid, so each refusal below is due to its one change."""
    assert parse_world(copy.deepcopy(TWO_WALLS)).name == 'two_walls'


@pytest.mark.parametrize('key', ['name', 'bounds', 'walls', 'robot', 'start', 'goal', 'sensor'])
def test_missing_key_is_refused(key):
    """Each required key, when missing, is named in the error."""
    _refused(_with([key], _DELETE), 'missing', key)


@pytest.mark.parametrize('path, value, fragments', [
    (['bounds'], [0.0, 0.0, 10.0], ('bounds', '4 numbers')),
    (['bounds'], 'big', ('bounds',)),
    (['wall_thickness'], 'thin', ('wall_thickness', 'number')),
    (['start'], [8.75, 'x', 0.0], ('start', 'number')),
    (['sensor', 'beams'], 3.5, ('sensor.beams', 'integer')),
    (['robot', 'radius'], True, ('robot.radius', 'number')),
])
def test_mistyped_key_is_refused(path, value, fragments):
    """A value of the wrong type names its key."""
    _refused(_with(path, value), *fragments)


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_number_is_refused(value):
    """Refuse NaN and infinities."""
    _refused(_with(['goal'], [value, 1.0]), 'goal', 'finite')


def test_zero_length_wall_is_refused():
    """A wall whose ends coincide is refused, naming its index."""
    _refused(_with(['walls'], [[1.0, 1.0, 1.0, 1.0]]), 'walls[0]', 'zero length')


@pytest.mark.parametrize('key', ['start', 'goal'])
def test_point_outside_bounds_is_refused(key):
    """Start or goal outside the bounds is refused."""
    _refused(_with([key], [11.0, 1.0] + ([0.0] if key == 'start' else [])), key, 'outside')


def test_start_too_close_to_wall_is_refused():
    """A start closer to a wall surface than the robot radius is refused."""
    _refused(_with(['start'], [5.54, 7.75, 0.0]), 'start', 'closer than the robot radius')


def test_goal_too_close_to_border_is_refused():
    """The outer walls count: a goal 0.1 m from the border is refused."""
    _refused(_with(['goal'], [0.1, 5.0]), 'goal', 'closer than the robot radius')


@pytest.mark.parametrize('path, value', [
    (['robot', 'radius'], 0.0), (['robot', 'radius'], -0.2),
    (['sensor', 'range'], 0.0), (['sensor', 'range'], -1.5),
])
def test_non_positive_radius_or_range_is_refused(path, value):
    """A radius or range of zero or less is refused."""
    _refused(_with(path, value), '.'.join(path), 'positive')


def test_unknown_world_name_lists_the_shipped_ones():
    """An unknown name says what exists."""
    with pytest.raises(WorldError) as error:
        load_world('no_such_world')
    assert 'two_walls' in str(error.value)


def test_broken_yaml_names_the_file(tmp_path):
    """A file that is not YAML names the file."""
    path = tmp_path / 'broken.yaml'
    path.write_text('name: [unclosed\n')
    with pytest.raises(WorldError) as error:
        load_world(path)
    assert str(path) in str(error.value)


def test_unknown_key_is_refused(tmp_path):
    """A misspelt key is not silently ignored."""
    data = copy.deepcopy(TWO_WALLS)
    data['wals'] = []
    path = tmp_path / 'typo.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(WorldError) as error:
        load_world(path)
    assert 'wals' in str(error.value)


# --- circles and maps -------------------------------------------------------------------------

MAP_YAML = {'image': 'map.png', 'resolution': 0.1, 'origin': [-1.0, 2.0, 0.0], 'negate': 0,
            'occupied_thresh': 0.65, 'free_thresh': 0.196}


def _map_world(folder, pixels, **world):
    """Write a map (image rows top first) and a world file using it; return the world file."""
    Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode='L').save(folder / 'map.png')
    (folder / 'map.yaml').write_text(yaml.safe_dump(MAP_YAML))
    data = {'name': 'mapped', 'map': 'map.yaml', 'robot': {'radius': 0.2},
            'start': [-0.5, 2.5, 0.0], 'goal': [2.5, 5.5], **world,
            'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 90}}
    path = folder / 'sub' / 'world.yaml'
    path.parent.mkdir(exist_ok=True)
    data['map'] = '../map.yaml'  # relative to the world file's own folder
    path.write_text(yaml.safe_dump(data))
    return path


def test_circles_are_posts_of_their_own_radius():
    """A circle is a wall whose ends coincide, its half-width the radius; clearance counts it."""
    world = parse_world(_with(['walls'], []) | {'circles': [[5.0, 5.0, 0.3]]})
    np.testing.assert_array_equal(world.segments()[0], [5.0, 5.0, 5.0, 5.0])
    assert world.half_widths().tolist() == [0.3, 0.05, 0.05, 0.05, 0.05]
    assert world.clearance(np.array([5.0, 6.0]))[0] == pytest.approx(0.7)


@pytest.mark.parametrize('circles, fragments', [
    ('posts', ('circles', 'list of [x, y, r]')),
    ([[5.0, 5.0]], ('circles[0]', '3 numbers')),
    ([[5.0, 5.0, -0.1]], ('circles[0] radius', 'positive')),
    ([[5.0, 5.0, 'big']], ('circles[0]', 'number')),
    ([[12.0, 5.0, 0.1]], ('circles[0]', 'leaves the bounds')),
])
def test_malformed_circles_are_refused(circles, fragments):
    """Each malformed circle names its entry."""
    _refused(_with(['walls'], []) | {'circles': circles}, *fragments)


def test_a_start_on_a_post_is_refused():
    """The posts count for the start's clearance."""
    _refused(_with(['walls'], []) | {'circles': [[8.75, 7.6, 0.2]]}, 'start', 'closer than')


def test_a_map_world_takes_walls_and_bounds_from_the_map(tmp_path):
    """Bounds are the map's area, the outer wall thickness its resolution, a wall per strip."""
    pixels = np.full((40, 40), 254)
    pixels[10, 5:30] = 0  # one wall, image row 10: map row 29
    world = load_world(_map_world(tmp_path, pixels))
    assert world.bounds == pytest.approx((-1.0, 2.0, 3.0, 6.0))
    assert world.wall_thickness_m == pytest.approx(0.1) and world.walls == ()
    np.testing.assert_allclose(world.map_walls, [[-0.45, 4.95, 1.95, 4.95]])
    assert world.half_widths().tolist() == pytest.approx([0.05] * 5)
    assert world.map_file == str(tmp_path / 'sub' / '..' / 'map.yaml')


def test_a_map_world_may_name_its_own_bounds_and_walls(tmp_path):
    """Given bounds, thickness and walls are kept beside the map's."""
    pixels = np.full((40, 40), 254)
    pixels[10, 5:30] = 0
    world = load_world(_map_world(tmp_path, pixels, bounds=[-1.0, 2.0, 4.0, 7.0],
                                  wall_thickness=0.2, walls=[[3.5, 2.0, 3.5, 4.0]]))
    assert world.bounds == (-1.0, 2.0, 4.0, 7.0) and len(world.segments()) == 6
    assert world.half_widths().tolist() == pytest.approx([0.1, 0.05, 0.1, 0.1, 0.1, 0.1])


def test_a_map_whose_walls_leave_the_bounds_is_refused(tmp_path):
    """Occupied cells outside given bounds are refused, naming the map."""
    pixels = np.full((40, 40), 254)
    pixels[10, 5:30] = 0
    with pytest.raises(WorldError, match="key 'map' has occupied cells outside the bounds"):
        load_world(_map_world(tmp_path, pixels, bounds=[-1.0, 2.0, 1.0, 6.0]))


def test_a_missing_map_image_is_refused_naming_the_key(tmp_path):
    """A map whose image is absent fails as the world's 'map' key."""
    path = _map_world(tmp_path, np.full((40, 40), 254))
    (tmp_path / 'map.png').unlink()
    with pytest.raises(WorldError, match="key 'map' '../map.yaml': .*cannot read the map image"):
        load_world(path)


def test_bad_map_thresholds_are_refused_naming_the_key(tmp_path):
    """Thresholds out of order fail as the world's 'map' key."""
    path = _map_world(tmp_path, np.full((40, 40), 254))
    (tmp_path / 'map.yaml').write_text(yaml.safe_dump(MAP_YAML | {'free_thresh': 0.7}))
    with pytest.raises(WorldError, match="key 'map' .*free_thresh < occupied_thresh"):
        load_world(path)


@pytest.mark.parametrize('value', [3, '', ['map.yaml']])
def test_a_map_that_is_no_path_is_refused(value):
    """The map key must be a file name."""
    _refused(_with(['walls'], []) | {'map': value}, 'map', 'path of a map_server map YAML')


def test_a_map_path_with_a_nul_is_refused_naming_the_key():
    """No file system takes a NUL in a name: open raises ValueError, the world says 'map'."""
    _refused(_with(['walls'], []) | {'map': 'a\x00.yaml'}, 'map', 'cannot read the map YAML')


def test_without_a_map_bounds_and_walls_stay_required():
    """Only a map lets bounds, wall_thickness and walls default."""
    _refused(_with(['wall_thickness'], _DELETE), 'missing', 'wall_thickness')


def test_the_shipped_office_is_a_400_by_400_map_at_5_cm():
    """The office world takes its 20 m x 20 m from its map, with a few hundred walls at most."""
    world = load_world('office')
    assert world.bounds == pytest.approx((-2.0, -1.0, 18.0, 19.0))
    assert world.map_half_width_m == pytest.approx(0.025) and len(world.circles) == 2
    assert 50 <= len(world.map_walls) <= 500


def test_a_sensor_sweeps_its_whole_range_unless_its_beams_are_sparse():
    """Out to where the gap between two beams is the robot's diameter: 2 r / increment."""
    full = parse_world(TWO_WALLS).sensor
    assert full.increment_rad == pytest.approx(math.radians(1.0))
    assert full.swept_range_m(0.2) == 1.5  # 22.9 m out, beyond the 1.5 m range
    half = parse_world({**TWO_WALLS, 'sensor': {'range': 3.0, 'fov_deg': 180, 'beams': 181}})
    assert half.sensor.increment_rad == pytest.approx(math.radians(1.0))
    sparse = parse_world({**TWO_WALLS, 'sensor': {'range': 3.5, 'fov_deg': 360, 'beams': 24}})
    assert sparse.sensor.swept_range_m(0.2) == pytest.approx(0.4 / (2 * math.pi / 24))
    assert sparse.sensor.swept_range_m(0.2) == pytest.approx(1.528, abs=1e-3)
    # A scan of one beam, or of beams all in one direction (as a faulty driver may declare),
    # has no wedge to trust or distrust: its range stands.
    for degenerate in (Sensor(3.0, 0.0, 1), Sensor(3.0, 0.0, 50)):
        assert degenerate.increment_rad == 0.0 and degenerate.swept_range_m(0.2) == 3.0
