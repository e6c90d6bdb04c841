"""The optimiser's memory file: exact round trip, atomic writes, bad files moved aside."""

import json
from dataclasses import replace
import os

import numpy as np
import pytest

from ehpf_ros.learning.evolution import Attempt, evolve_route
from ehpf_ros.learning.memory import (FORMAT_TAG, FORMAT_VERSION, load_memory, Memory,
                                      memory_from_dict, memory_to_dict, MemoryFileError,
                                      save_memory)
from ehpf_ros.learning.routes import EvolutionSettings, Mode
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import load_world

FAST = EvolutionSettings(generations=5)


def sample_memory() -> Memory:
    """Return a memory of two_walls after one scan, with awkward floats in every field."""
    world = load_world('two_walls')
    sensed = SensedMap.for_world(world)
    walls = WallGeometry.of(world.segments(), world.wall_thickness_m / 2)
    angles = world.start[2] + beam_angles(world.sensor)
    origin = np.array(world.start[:2])
    sensed.add_scan(origin, angles, cast_rays(origin, angles, walls, world.sensor.range_m),
                    world.sensor.range_m)
    rng = np.random.default_rng(4)
    driven = np.cumsum(rng.normal(0.0, 0.1, size=(40, 2)), axis=0) + origin
    attempt = Attempt(projected_points=driven[::7] + 1e-13, driven_path=driven)
    memory = Memory(world_name='two_walls', mode=Mode.EXPLORE, sensed_map=sensed,
                    attempts=[attempt], status='goal reached')
    memory.current = Attempt(np.zeros((0, 2)), driven[:3] / 3.0, reached_goal=False)
    memory.last_route = evolve_route(memory.attempts, sensed, world.start[:2], driven[-1],
                                     world.robot_radius_m, memory.mode, seed=1, settings=FAST)
    return memory


def test_round_trip_is_exact_and_gives_the_same_evolved_route(tmp_path):
    memory = sample_memory()
    path = save_memory(memory, tmp_path / 'sub' / 'memory.json')
    loaded = load_memory(path, world_name='two_walls', mode='explore')
    assert loaded.moved_to is None and 'loaded' in loaded.message
    assert loaded.memory == memory
    assert loaded.memory.last_route == memory.last_route
    assert loaded.memory.current.reached_goal is False
    assert np.array_equal(loaded.memory.attempts[0].driven_path, memory.attempts[0].driven_path)
    # A restart evolves exactly what the running optimiser would have.
    goal = memory.attempts[0].driven_path[-1]
    again = evolve_route(loaded.memory.attempts, loaded.memory.sensed_map, (8.75, 7.9), goal,
                         0.2, loaded.memory.mode, seed=1, settings=FAST)
    assert again == memory.last_route
    data = json.loads(path.read_text())
    assert data['format'] == FORMAT_TAG and data['version'] == FORMAT_VERSION
    assert data['world'] == 'two_walls'
    # The margin a narrow way held the route to comes back; a file without one had the default.
    memory.last_route = replace(memory.last_route, hard_margin_m=0.0534)
    assert load_memory(save_memory(memory, path), 'two_walls', 'explore').memory.last_route \
        == memory.last_route
    del data['last_route']['hard_margin_m']
    path.write_text(json.dumps(data))
    assert load_memory(path, 'two_walls', 'explore').memory.last_route.hard_margin_m == 0.06


def test_save_is_atomic_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    memory = sample_memory()
    path = tmp_path / 'memory.json'
    save_memory(memory, path)
    first = path.read_bytes()
    memory.status = 'driving'
    save_memory(memory, path)
    assert os.listdir(tmp_path) == ['memory.json']
    assert path.read_bytes() != first

    def failing_replace(source, target):
        raise OSError('disk full')

    memory.status = 'never written'
    monkeypatch.setattr(os, 'replace', failing_replace)
    with pytest.raises(OSError, match='disk full'):
        save_memory(memory, path)
    assert os.listdir(tmp_path) == ['memory.json']
    assert json.loads(path.read_text())['status'] == 'driving'


def test_missing_file_starts_afresh_without_moving_anything(tmp_path):
    result = load_memory(tmp_path / 'absent.json')
    assert result.memory is None and result.moved_to is None
    assert 'no memory file' in result.message
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize('content', [b'{"format": "ehpf_ros.optim', b'\xff\xfe garbage',
                                     b'[1, 2, 3]', b''])
def test_corrupt_file_is_moved_aside_and_reported(tmp_path, content):
    path = tmp_path / 'memory.json'
    path.write_bytes(content)
    result = load_memory(path, world_name='two_walls')
    assert result.memory is None
    assert not path.exists()
    assert result.moved_to.parent == tmp_path
    assert result.moved_to.name.startswith('memory.json.corrupt-')
    assert result.moved_to.read_bytes() == content
    assert 'corrupt' in result.message and str(result.moved_to) in result.message


def test_malformed_content_with_the_right_tag_counts_as_corrupt(tmp_path):
    data = memory_to_dict(sample_memory())
    data['attempts'][0]['driven_path'] = [[1.0, 2.0, 3.0]]
    path = tmp_path / 'memory.json'
    path.write_text(json.dumps(data))
    result = load_memory(path)
    assert result.memory is None and 'driven_path' in result.message
    assert result.moved_to.name.startswith('memory.json.corrupt-')
    with pytest.raises(MemoryFileError, match='sensed map'):
        memory_from_dict({**memory_to_dict(sample_memory()), 'sensed_map': {'state': 'x'}})


@pytest.mark.parametrize('change, expected', [
    ({'world': 'house'}, "world 'house'"),
    ({'version': FORMAT_VERSION + 1}, 'format version'),
    ({'format': 'someone.else'}, 'format tag'),
    ({'mode': 'conservative'}, "mode 'conservative'"),
])
def test_foreign_file_is_moved_aside_and_reported(tmp_path, change, expected):
    path = tmp_path / 'memory.json'
    text = json.dumps({**memory_to_dict(sample_memory()), **change})
    path.write_text(text)
    result = load_memory(path, world_name='two_walls', mode=Mode.EXPLORE)
    assert result.memory is None and not path.exists()
    assert result.moved_to.name.startswith('memory.json.foreign-')
    assert result.moved_to.read_text() == text
    assert 'foreign' in result.message and expected in result.message
    # A second bad file moved aside in the same instant gets its own name.
    path.write_text(text)
    second = load_memory(path, world_name='two_walls', mode=Mode.EXPLORE)
    assert second.moved_to != result.moved_to and second.moved_to.exists()
    assert len(os.listdir(tmp_path)) == 2
