"""The changing suite: seeded, its kinds in turn, and each change does what its kind says."""

import numpy as np
import pytest

from ehpf_ros.evaluation.campaign import family_of, generated_worlds
from ehpf_ros.evaluation.changing_worlds import change_kind_of, CHANGE_KINDS, changing_suite
from ehpf_ros.evaluation.shortest_path import shortest_path
from ehpf_ros.world.model import load_world, point_segment_distance

COUNT = 6  # two worlds of each kind


@pytest.fixture(scope='module')
def suite():
    """Return the first worlds of the changing suite of seed 0."""
    return changing_suite(COUNT, 0)


def test_the_suite_is_seeded_and_takes_the_kinds_in_turn(suite):
    """The same seed draws the same worlds; the kinds cycle; names tell the kind."""
    assert [w.name for w in changing_suite(COUNT, 0)] == [w.name for w in suite]
    assert changing_suite(COUNT, 0) == suite
    kinds = [change_kind_of(w.name) for w in suite]
    assert kinds == list(CHANGE_KINDS) * (COUNT // len(CHANGE_KINDS))
    assert [family_of(w.name) for w in suite] == kinds
    with pytest.raises(ValueError):
        change_kind_of('crossing_r17_fov180_0')


def test_a_disc_crosses_the_straight_line_clear_of_start_and_goal(suite):
    """The disc's way crosses the line from start to goal, well away from both."""
    for world in suite:
        if change_kind_of(world.name) != 'disc':
            continue
        disc = world.changes.moving[0]
        start, goal = np.array(world.start[:2]), np.array(world.goal)
        way = np.array(disc.waypoints).reshape(1, 4)
        assert point_segment_distance(np.array([start, goal]), way).min() > (
            disc.radius_m + world.robot_radius_m)
        # The two ends lie on either side of the line.
        side = [np.cross(goal - start, np.array(end) - start) for end in disc.waypoints]
        assert side[0] * side[1] < 0


def test_a_closing_wall_lengthens_the_way_and_an_opening_one_shortens_it(suite):
    """From attempt 2 on the shortest path is longer (a door closed) or shorter (a shortcut)."""
    for world in suite:
        kind = change_kind_of(world.name)
        if kind == 'disc':
            continue
        first = shortest_path(world.layout(1)).length_m
        later = shortest_path(world.layout(3)).length_m
        assert (later > first) if kind == 'door_closes' else (later < first)


def test_the_campaign_generates_the_changing_suite(tmp_path):
    """--generate changing:3 writes the first three worlds, each family its change's kind."""
    worlds = generated_worlds('changing:3', 0, tmp_path)
    assert [w.family for w in worlds] == list(CHANGE_KINDS)
    assert load_world(worlds[0].path).changes == changing_suite(3, 0)[0].changes
