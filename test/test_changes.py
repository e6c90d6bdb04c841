"""What changes in a world: the keys load and are checked, the motion is what the file says."""

import copy
import math

import numpy as np
import pytest

from ehpf_ros.world.changes import Changes, Door, MovingDisc
from ehpf_ros.world.model import load_world, parse_world, WorldError

# A 6 m x 3 m corridor, start on the left, goal on the right.
CORRIDOR = {
    'name': 'corridor', 'bounds': [0.0, 0.0, 6.0, 3.0], 'wall_thickness': 0.1, 'walls': [],
    'robot': {'radius': 0.2}, 'start': [1.0, 1.5, 0.0], 'goal': [5.0, 1.5],
    'sensor': {'range': 3.0, 'fov_deg': 360, 'beams': 360},
}
LOOP = {'radius': 0.2, 'speed': 0.5, 'waypoints': [[2.0, 0.4], [2.0, 2.6]]}
BOUNCE = {'radius': 0.25, 'start': [3.0, 1.0], 'velocity': [0.4, -0.3],
          'box': [2.0, 0.0, 5.0, 3.0]}
PERIODIC_DOOR = {'wall': [3.0, 0.0, 3.0, 3.0], 'period': 10.0, 'open': 4.0, 'phase': 1.0}
TIMED_DOOR = {'wall': [4.0, 0.0, 4.0, 3.0], 'open_at': [[0.0, 5.0], [20.0, 30.0]]}


def changing(**keys):
    """Return the corridor with the given change keys."""
    return parse_world({**copy.deepcopy(CORRIDOR), **keys})


def test_a_static_world_has_no_changes():
    """Old world files load unchanged: nothing moves, opens or comes and goes."""
    for name in ('two_walls', 'house'):
        world = load_world(name)
        assert not world.changes
        assert world.changes == Changes()


def test_a_disc_on_waypoints_goes_round_the_loop_at_its_speed():
    """Out along the first leg, back along the closing one, a loop of 4.4 m every 8.8 s."""
    disc = changing(moving=[LOOP]).changes.moving[0]
    assert disc.position(0.0) == pytest.approx([2.0, 0.4])
    assert disc.position(2.0) == pytest.approx([2.0, 1.4])
    assert disc.velocity_at(2.0) == pytest.approx([0.0, 0.5])
    assert disc.position(6.0) == pytest.approx([2.0, 1.8])  # 0.8 m back from the far end
    assert disc.velocity_at(6.0) == pytest.approx([0.0, -0.5])
    assert disc.position(8.8 + 2.0) == pytest.approx(disc.position(2.0))


def test_a_bouncing_disc_reflects_off_its_box_and_stays_inside():
    """Its centre folds into the box shrunk by its radius; the velocity turns at each side."""
    disc = changing(moving=[BOUNCE]).changes.moving[0]
    assert disc.position(1.0) == pytest.approx([3.4, 0.7])
    # x: 3 + 0.4 t reaches 4.75 at t = 4.375; y: 1 - 0.3 t reaches 0.25 at t = 2.5.
    assert disc.position(3.0) == pytest.approx([4.2, 0.25 + 0.15])
    assert disc.velocity_at(3.0) == pytest.approx([0.4, 0.3])
    assert disc.velocity_at(5.0) == pytest.approx([-0.4, 0.3])
    times = np.linspace(0.0, 100.0, 2001)
    centres = np.array([disc.position(t) for t in times])
    assert np.all(centres >= np.array([2.25, 0.25]) - 1e-12)
    assert np.all(centres <= np.array([4.75, 2.75]) + 1e-12)
    # Between samples it moves at its speed, never jumps.
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    assert steps.max() <= 0.5 * (times[1] - times[0]) + 1e-9


def test_doors_open_on_their_period_or_in_their_intervals():
    """The periodic door is shut before its phase and open 4 s of every 10; the other as told."""
    periodic, timed = changing(doors=[PERIODIC_DOOR, TIMED_DOOR]).changes.doors
    assert [periodic.is_open(t) for t in (0.5, 1.0, 4.9, 5.0, 11.0, 15.5)] == [
        False, True, True, False, True, False]
    assert [timed.is_open(t) for t in (0.0, 4.99, 5.0, 19.0, 25.0, 30.0)] == [
        True, True, False, False, True, False]


def test_walls_stand_in_the_attempts_they_name():
    """A wall from attempt 2 on, and one until attempt 1, give each attempt its layout."""
    changes = changing(attempt_walls=[{'wall': [3.0, 0.0, 3.0, 1.0], 'from_attempt': 2},
                                      {'wall': [4.0, 2.0, 4.0, 3.0], 'until_attempt': 1}],
                       doors=[TIMED_DOOR]).changes
    assert changes.walls_at(1, 0.0).tolist() == [[4.0, 2.0, 4.0, 3.0]]
    assert changes.walls_at(1, 10.0).tolist() == [[4.0, 0.0, 4.0, 3.0], [4.0, 2.0, 4.0, 3.0]]
    assert changes.walls_at(3, 0.0).tolist() == [[3.0, 0.0, 3.0, 1.0]]
    assert len(changes.all_walls()) == 3


@pytest.mark.parametrize('keys, fragments', [
    ({'moving': 'a disc'}, ["'moving'", 'list of mappings']),
    ({'moving': [{'radius': 0.2, 'speed': 0.5}]}, ["'moving[0]'", 'waypoints']),
    ({'moving': [{**LOOP, 'speed': 6.0}]}, ["'moving[0].speed'", 'from 0 to 5']),
    ({'moving': [{**LOOP, 'waypoints': [[2.0, 0.1], [2.0, 2.6]]}]},
     ["'moving[0].waypoints[0]'", 'leaves the bounds', 'radius']),
    ({'moving': [{**LOOP, 'waypoints': [[2.0, 1.0], [2.0, 1.0]]}]},
     ["'moving[0].waypoints'", 'one point']),
    ({'moving': [{**BOUNCE, 'box': [2.0, 0.0, 2.3, 3.0]}]}, ["'moving[0].box'", 'across']),
    ({'moving': [{**BOUNCE, 'colour': 'red'}]}, ["'moving[0]'", 'unknown', 'colour']),
    ({'moving': [{**LOOP, 'waypoints': [[1.2, 1.5], [2.0, 2.6]]}]},
     ["'moving[0]'", 'on the robot at the start']),
    ({'doors': [{'wall': [3.0, 0.0, 3.0, 3.0]}]}, ["'doors[0]'", 'open_at', 'period']),
    ({'doors': [{**PERIODIC_DOOR, 'open': 12.0}]}, ["'doors[0].open'", 'period 10']),
    ({'doors': [{**TIMED_DOOR, 'open_at': [[5.0, 2.0]]}]}, ["'doors[0].open_at[0]'", 'from < to']),
    ({'doors': [{**PERIODIC_DOOR, 'wall': [3.0, 0.0, 3.0, 4.0]}]},
     ["'doors[0].wall'", 'leaves the bounds']),
    ({'doors': [{**PERIODIC_DOOR, 'wall': [1.0, 0.0, 1.0, 3.0]}]},
     ["'start'", 'door or attempt wall']),
    ({'attempt_walls': [{'wall': [3.0, 0.0, 3.0, 3.0]}]}, ["'attempt_walls[0]'", 'every attempt']),
    ({'attempt_walls': [{'wall': [3.0, 0.0, 3.0, 3.0], 'from_attempt': 3, 'until_attempt': 2}]},
     ["'attempt_walls[0]'", 'never']),
    ({'attempt_walls': [{'wall': [3.0, 0.0, 3.0, 3.0], 'from_attempt': 0}]},
     ["'attempt_walls[0].from_attempt'", 'from 1']),
])
def test_malformed_changes_are_refused_naming_the_key(keys, fragments):
    """Every malformed change entry fails to load, and the message says where and why."""
    with pytest.raises(WorldError) as error:
        changing(**keys)
    for fragment in fragments:
        assert fragment in str(error.value)


def test_the_kinematics_are_those_of_the_dataclasses_alone():
    """Built by hand (no world file), a disc and a door behave as loaded ones do."""
    disc = MovingDisc(0.1, waypoints=((0.0, 0.0), (3.0, 4.0)), speed_mps=1.0)
    assert disc.position(2.5) == pytest.approx([1.5, 2.0])
    assert math.hypot(*disc.velocity_at(7.0)) == pytest.approx(1.0)
    assert Door((0.0, 0.0, 1.0, 0.0), period_s=2.0, open_s=1.0).is_open(2.5)
    # A box just the disc's width leaves it no room across: it moves along the other axis only.
    narrow = MovingDisc(0.5, start=(1.0, 1.0), velocity=(0.3, 0.2), box=(0.5, 0.0, 1.5, 4.0))
    assert narrow.position(3.0) == pytest.approx([1.0, 1.6])
    assert narrow.velocity_at(3.0) == pytest.approx([0.0, 0.2])


def test_a_changing_world_is_written_and_read_back_equal(tmp_path):
    """world_to_dict keeps every change: nothing of the file is lost on the way back."""
    from ehpf_ros.evaluation.worldgen import write_world
    world = changing(moving=[LOOP, BOUNCE], doors=[PERIODIC_DOOR, TIMED_DOOR],
                     attempt_walls=[{'wall': [3.5, 0.0, 3.5, 1.0], 'until_attempt': 2}])
    again = load_world(write_world(world, tmp_path / 'again.yaml'))
    assert again.changes == world.changes and again.changes


def test_the_layout_of_an_attempt_is_its_standing_walls_and_nothing_that_moves():
    """Attempt walls join the walls in the attempts they stand in; doors and discs are gone."""
    world = changing(moving=[LOOP], doors=[PERIODIC_DOOR],
                     attempt_walls=[{'wall': [3.5, 0.0, 3.5, 1.0], 'from_attempt': 2}])
    first, second = world.layout(1), world.layout(2)
    assert not first.changes and not second.changes
    assert first.walls == () and second.walls == ((3.5, 0.0, 3.5, 1.0),)
    assert len(second.segments()) == len(world.segments()) + 1
    static = load_world('two_walls')
    assert static.layout(3) is static
