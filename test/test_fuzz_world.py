"""
Fuzzing world files: every malformed world is refused with a WorldError that names its key.

Hypothesis mutates the mapping of a valid world file (wrong types, out-of-range and non-finite
numbers, degenerate walls, huge sizes, start and goal outside the bounds or inside walls,
missing and unknown keys) and feeds it to :func:`ehpf_ros.world.model.parse_world`, and through a
YAML file to :func:`ehpf_ros.world.model.load_world`. A world that is accepted must build the
physics world, its lidar and a navigator; :mod:`ehpf_ros.evaluation.worldgen` output round-trips.

Hypothesis runs the profile ``EHPF_HYPOTHESIS_PROFILE`` names (``ci`` by default,
or ``long``), registered in ``conftest.py``.
"""

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import costly_examples
from hypothesis import example, given, settings, strategies as st

from ehpf_ros.evaluation.worldgen import ALL_KINDS, random_world, world_to_dict, write_world
from ehpf_ros.planning.navigator import Navigator
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.sim.physics import Lidar, PhysicsWorld
from ehpf_ros.world.model import (load_world, MAX_BEAMS, MAX_SENSOR_RANGE_M, MAX_WORLD_SIDE_M,
                                  OPTIONAL_KEYS, parse_world, World, WorldError)


BASE = {
    'name': 'fuzz',
    'bounds': [0.0, 0.0, 10.0, 8.0],
    'wall_thickness': 0.1,
    'walls': [[3.0, 0.0, 3.0, 5.0], [6.0, 3.0, 6.0, 8.0]],
    'robot': {'radius': 0.2},
    'start': [1.0, 1.0, 90.0],
    'goal': [9.0, 7.0],
    'sensor': {'range': 1.5, 'fov_deg': 360, 'beams': 360},
    'rooms': [{'name': 'left', 'rect': [0.0, 0.0, 3.0, 8.0]}],
    'circles': [[4.5, 6.0, 0.3]],
}
# Where a value lives in the mapping: the key the error names (sub-keys with their parent).
LEAVES = {
    ('name',): 'name', ('bounds',): 'bounds', ('bounds', 0): 'bounds', ('bounds', 2): 'bounds',
    ('wall_thickness',): 'wall_thickness', ('walls',): 'walls', ('walls', 0): 'walls[0]',
    ('walls', 1, 3): 'walls[1]', ('robot',): 'robot', ('robot', 'radius'): 'robot.radius',
    ('start',): 'start', ('start', 0): 'start', ('start', 2): 'start', ('goal',): 'goal',
    ('goal', 1): 'goal', ('sensor',): 'sensor', ('sensor', 'range'): 'sensor.range',
    ('sensor', 'fov_deg'): 'sensor.fov_deg', ('sensor', 'beams'): 'sensor.beams',
    ('rooms',): 'rooms', ('rooms', 0): 'rooms[0]', ('rooms', 0, 'rect'): 'rooms[0].rect',
    ('circles',): 'circles', ('circles', 0): 'circles[0]', ('circles', 0, 2): 'circles[0]',
    ('map',): 'map',
}
# Keys whose change can make the start or the goal the first thing found wrong.
SHAPES_THE_FREE_SPACE = {'bounds', 'wall_thickness', 'walls', 'robot', 'circles', 'map'}
HUGE = 1e300  # far beyond any size the package can hold a map of

# Values of every kind YAML can carry, with the numbers that break geometry.
weird_numbers = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, HUGE, -HUGE,
                                 1e-300, 5e-324, 2 ** 63, -(2 ** 63), 0, 1, True, False])
weird_values = st.one_of(
    weird_numbers,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2 ** 70), max_value=2 ** 70),
    st.none(), st.text(max_size=8), st.just(''), st.just('1.0'),
    st.lists(weird_numbers, max_size=6),
    st.dictionaries(st.text(max_size=4), weird_numbers, max_size=3))


def mutated(data, path, value):
    """Return a deep copy of a world mapping with the value at ``path`` replaced."""
    copy = yaml.safe_load(yaml.safe_dump(data))
    holder = copy
    for key in path[:-1]:
        holder = holder[key]
    holder[path[-1]] = value
    return copy


def assert_refused_naming(data, keys):
    """Parse ``data``: either a World, or a WorldError that names one of ``keys``."""
    try:
        world = parse_world(data, source='<fuzz>')
    except WorldError as error:
        text = str(error)
        assert text.startswith('<fuzz>: '), text
        assert any(f"'{key}'" in text or f'{key}' in text for key in keys), (keys, text)
        return None
    assert isinstance(world, World)
    return world


def test_the_base_world_is_valid():
    """The mapping every fuzzed world starts from is itself accepted."""
    world = parse_world(BASE)
    assert world.walls == ((3.0, 0.0, 3.0, 5.0), (6.0, 3.0, 6.0, 8.0))
    assert world.sensor.beams == 360


@given(path=st.sampled_from(sorted(LEAVES, key=str)), value=weird_values)
@example(path=('bounds', 2), value=HUGE)  # a 1e300 m world: no map can cover it
@example(path=('bounds', 0), value=-HUGE)
@example(path=('sensor', 'range'), value=HUGE)  # a local field of 1e300 m
@example(path=('sensor', 'beams'), value=2 ** 63)  # a lidar of 9e18 beams
@example(path=('walls', 0), value=[1.0, 1.0, 1.0, 1.0])  # zero length
@example(path=('walls', 0), value=[1.0, 1.0, math.nan, 2.0])
@example(path=('walls', 0), value=[1.0, 1.0, 2.0, math.inf])
@example(path=('start', 0), value=-5.0)  # outside the bounds
@example(path=('goal', 1), value=HUGE)
@example(path=('robot', 'radius'), value=HUGE)
@example(path=('sensor', 'fov_deg'), value=True)  # a bool is not a number
@example(path=('rooms',), value=math.nan)  # was a TypeError: rooms not a list
@example(path=('map',), value='\x00')  # was a ValueError: embedded null byte
def test_one_bad_value_is_refused_naming_its_key(path, value):
    """Any single replaced value gives a World or a WorldError naming the key, nothing else."""
    key = LEAVES[path]
    keys = {key, key.split('[')[0].split('.')[0]}
    if keys & SHAPES_THE_FREE_SPACE:
        keys |= {'start', 'goal'}
    if key.startswith('bounds'):
        keys |= {'bounds'}
    world = assert_refused_naming(mutated(BASE, path, value), keys)
    if world is not None:
        assert_usable(world)


@given(key=st.sampled_from(sorted(BASE)), extra=st.text(min_size=1, max_size=10))
@example(key='bounds', extra='map')  # a known key that BASE does not use is no unknown one
def test_missing_and_unknown_keys_are_named(key, extra):
    """A missing required key, or an unknown one, is named in the error."""
    data = dict(BASE)
    del data[key]
    if key == 'rooms':  # optional: still a world
        assert parse_world(data).rooms == ()
    elif key == 'circles':
        assert parse_world(data).circles == ()
    else:
        with pytest.raises(WorldError, match=f"'{key}'"):
            parse_world(data)
    if extra not in BASE and extra not in OPTIONAL_KEYS:  # 'map' is known, not in BASE
        with pytest.raises(WorldError, match='unknown key') as error:
            parse_world({**BASE, extra: 1})
        assert repr(extra) in str(error.value)


@given(data=st.one_of(st.none(), st.integers(), st.text(max_size=20),
                      st.lists(st.integers(), max_size=3), st.floats()))
def test_a_world_file_that_is_not_a_mapping_is_refused(data):
    """A YAML document that is not a mapping is refused, saying what it is instead."""
    with pytest.raises(WorldError, match='must be a mapping'):
        parse_world(data)


# Worlds drawn from scratch: any bounds, walls, robot, sensor, start and goal, sizes up to huge.
coordinate = st.one_of(st.floats(-20.0, 40.0), weird_numbers)
size = st.one_of(st.floats(1e-3, 200.0), st.floats(0.0, HUGE), weird_numbers)


@st.composite
def drawn_worlds(draw):
    """Return a world-file mapping with values drawn anywhere (mostly plausible)."""
    x0, y0 = draw(st.floats(-20.0, 20.0)), draw(st.floats(-20.0, 20.0))
    width, height = draw(size), draw(size)
    walls = draw(st.lists(st.lists(coordinate, min_size=4, max_size=4), max_size=6))
    return {
        'name': draw(st.one_of(st.just('drawn'), st.text(max_size=5))),
        'bounds': [x0, y0, x0 + width if isinstance(width, float) else width,
                   y0 + height if isinstance(height, float) else height],
        'wall_thickness': draw(size),
        'walls': walls,
        'robot': {'radius': draw(size)},
        'start': [draw(coordinate), draw(coordinate), draw(st.floats(-720.0, 720.0))],
        'goal': [draw(coordinate), draw(coordinate)],
        'sensor': {'range': draw(size), 'fov_deg': draw(st.one_of(st.floats(0.0, 400.0), size)),
                   'beams': draw(st.one_of(st.integers(-5, 2000),
                                           st.integers(0, 2 ** 40), weird_numbers))},
    }


@given(data=drawn_worlds())
@example(data={**BASE, 'bounds': [0.0, 0.0, 1e300, 1e300], 'goal': [9.0, 7.0]})
@example(data={**BASE, 'wall_thickness': 5e-324, 'robot': {'radius': 5e-324}})
@example(data={**BASE, 'sensor': {'range': 1.5, 'fov_deg': 1e-300, 'beams': 2}})
@example(data={**BASE, 'walls': [[5.0, 5.0, 5.0 + 1e-12, 5.0]]})
def test_drawn_worlds_are_refused_clearly_or_usable(data):
    """A drawn world is a clear WorldError naming a key, or one the whole package can use."""
    keys = set(BASE) | {'walls['}  # any key may be the first found wrong
    world = assert_refused_naming(data, keys)
    if world is not None:
        assert_usable(world)


def assert_usable(world: World):
    """Check that the simulator and the planner can be built on an accepted world."""
    width, height = world.bounds[2] - world.bounds[0], world.bounds[3] - world.bounds[1]
    assert 0.0 < width <= MAX_WORLD_SIDE_M and 0.0 < height <= MAX_WORLD_SIDE_M
    assert 0.0 < world.sensor.range_m <= MAX_SENSOR_RANGE_M
    assert 2 <= world.sensor.beams <= MAX_BEAMS
    physics = PhysicsWorld(world, 0.01)
    lidar = Lidar(world.sensor, physics.wall_geometry())
    ranges = lidar.scan(physics.pose)
    assert len(ranges) == world.sensor.beams
    assert not np.isnan(ranges).any()
    physics.set_command(0.5, 1.0)
    physics.step(5)
    assert np.all(np.isfinite(physics.pose))
    navigator = Navigator(RobotModel.of(world))
    assert navigator.goal is not None, navigator.message


@given(text=st.one_of(st.text(max_size=60), st.sampled_from([
    '', '{', 'bounds: [0, 0', ': :', '- 1\n- 2', '!!python/object:os.system x', 'a: *b',
    'name: x\nname: y', '\t', 'bounds: .nan', '\x00'])))
def test_load_world_refuses_unreadable_yaml(text):
    """Text that is not a world file is a WorldError naming the file, never a YAML error."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'bad.yaml'
        path.write_text(text)
        with pytest.raises(WorldError) as error:
            load_world(path)
        assert str(path) in str(error.value)


@given(path=st.sampled_from(sorted(LEAVES, key=str)), value=weird_values)
@settings(max_examples=costly_examples(2, 10))
def test_load_world_through_a_file(path, value):
    """A mutated mapping written as YAML loads to the same answer as parsing it."""
    data = mutated(BASE, path, value)
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / 'w.yaml'
        file.write_text(yaml.safe_dump(data))
        try:
            parsed = parse_world(yaml.safe_load(file.read_text()), source=str(file),
                                 folder=file.parent)
        except WorldError as error:
            with pytest.raises(WorldError) as loaded:
                load_world(file)
            assert str(loaded.value) == str(error)
        else:
            assert load_world(file) == parsed


@given(seed=st.integers(0, 10 ** 6), kind=st.sampled_from(ALL_KINDS))
@settings(max_examples=costly_examples(5, 8))
def test_worldgen_worlds_round_trip(seed, kind):
    """A random world's mapping parses back equal, and so does its written file."""
    world = random_world(seed, kind)
    assert parse_world(world_to_dict(world), source=world.source) == world
    with tempfile.TemporaryDirectory() as folder:
        loaded = load_world(write_world(world, Path(folder) / 'w.yaml'))
    assert loaded == World(**{**world.__dict__, 'source': loaded.source})
