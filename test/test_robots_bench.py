"""The robots bench: its robots, one run end to end, its figures and options (no ROS run)."""

import math

from conftest import load_bench
import pytest

from ehpf_ros.world.model import parse_world, Sensor


@pytest.fixture(scope='module')
def bench():
    """Load bench/robots_bench.py as a module."""
    return load_bench('robots_bench')


def test_every_robot_is_a_valid_world_file_robot(bench):
    """Each robot's sensor and radius pass the world file's checks; the ring is sparse."""
    base = {'name': 'w', 'bounds': [0.0, 0.0, 10.0, 10.0], 'wall_thickness': 0.1, 'walls': [],
            'start': [1.0, 1.0, 0.0], 'goal': [9.0, 9.0]}
    for sensor, radius in bench.ROBOTS.values():
        world = parse_world({**base, 'robot': {'radius': radius}, 'sensor': sensor})
        assert isinstance(world.sensor, Sensor)
    ring, radius = bench.ROBOTS['ring24']
    ring = parse_world({**base, 'robot': {'radius': radius}, 'sensor': ring}).sensor
    assert ring.swept_range_m(radius) < ring.range_m


def test_one_run_reaches_the_goal_and_is_told_in_a_line(bench):
    """A 60 degree camera-like sensor crossing walls: reached, a ratio, no contact."""
    row = bench.run('fov60', 'crossing', 7)
    assert row['message'] == '' and row['reached'], row
    assert 1.0 <= row['ratio'] < 1.5 and row['contacts'] == 0 and row['fields'] > 0
    assert bench.line(row).strip().startswith('crossing_fov60: ')
    failed = dict(row, reached=False, ratio=math.nan, state='unreachable')
    f = bench.figures([row, failed, {'robot': 'x', 'family': 'y', 'message': 'Boom'}])
    assert (f['runs'], f['success'], f['errors']) == (3, 1, 1)
    assert f['mean'] == pytest.approx(row['ratio']) == f['worst']


def test_unknown_robots_are_refused(bench, capsys):
    """An unknown robot name ends the command line with the choices."""
    with pytest.raises(SystemExit):
        bench.parse_args(['--robots', 'ring24,hexapod'])
    assert 'hexapod' in capsys.readouterr().err
