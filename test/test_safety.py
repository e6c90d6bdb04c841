"""The last check on every command: the robot stops short of a return in its way."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ehpf_ros.planning.safety import (arc_points, back_up_command, FLOOR_M, guard, keeping_off,
                                      MOVING_MARGIN_M, speed_to_stop_within, STOP_MARGIN_M,
                                      stopping_distance)

RADIUS_M = 0.2  # [m]


def distances_to(points):
    """Return the distance function to a fixed set of returns (K, 2)."""
    tree = cKDTree(np.asarray(points, dtype=float).reshape(-1, 2))
    return lambda xy: tree.query(np.asarray(xy, dtype=float).reshape(-1, 2))[0]


def test_the_stopping_speed_inverts_the_stopping_distance():
    for speed in (0.0, 0.1, 0.35, 0.5):
        assert speed_to_stop_within(stopping_distance(speed)) == pytest.approx(speed)
    assert speed_to_stop_within(-1.0) == 0.0


def test_arcs_are_straight_or_circular_and_as_long_as_asked():
    straight = arc_points((1.0, 2.0, math.pi / 2), 0.5, 0.0, 0.3)
    assert np.allclose(straight[-1], (1.0, 2.3))
    # A quarter circle of radius 0.5 m: v / w = 0.5, length pi / 4.
    quarter = arc_points((0.0, 0.0, 0.0), 0.5, 1.0, math.pi / 4)
    assert np.allclose(quarter[-1], (0.5, 0.5), atol=1e-9)
    assert np.allclose(np.hypot(quarter[:, 0], quarter[:, 1] - 0.5), 0.5)
    backwards = arc_points((0.0, 0.0, 0.0), -0.2, 0.0, 0.1)
    assert np.allclose(backwards[-1], (-0.1, 0.0))


def test_nothing_in_the_way_leaves_the_command_alone():
    beside = distances_to([[0.0, RADIUS_M + 0.05], [5.0, 0.0]])  # alongside, and far ahead
    kept = guard((0.0, 0.0, 0.0), 0.5, 0.0, beside, RADIUS_M)
    assert (kept.linear_mps, kept.angular_radps, kept.held) == (0.5, 0.0, False)
    assert not guard((0.0, 0.0, 0.0), 0.5, 0.0, lambda xy: np.full(len(xy), np.inf),
                     RADIUS_M).held


def test_a_return_ahead_slows_the_robot_to_stop_short_of_it_and_then_stops_it():
    """Both speeds scale together; the allowed speed stops the disk at the margin."""
    for gap in (0.05, 0.12, 0.15):  # [m] between the disk's front and the return
        ahead = distances_to([[RADIUS_M + gap, 0.0]])
        slowed = guard((0.0, 0.0, 0.0), 0.5, 0.2, ahead, RADIUS_M)
        assert slowed.held and 0.0 < slowed.fraction < 1.0
        assert slowed.angular_radps == pytest.approx(0.2 * slowed.fraction)
        # Braking from the allowed speed ends short of the margin, and by less than 2 cm.
        stop = stopping_distance(slowed.linear_mps)
        assert gap - STOP_MARGIN_M - 0.02 < stop <= gap - STOP_MARGIN_M + 1e-9
    touching = distances_to([[RADIUS_M + STOP_MARGIN_M + 0.005, 0.0]])
    stopped = guard((0.0, 0.0, 0.0), 0.3, 0.7, touching, RADIUS_M)
    assert (stopped.linear_mps, stopped.angular_radps, stopped.fraction) == (0.0, 0.7, 0.0)


def test_inside_the_margin_the_robot_creeps_on_to_the_floor_or_backs_away():
    """Beside a wall nearer than the margin: along it freely, towards it down to the floor."""
    wall = np.column_stack([np.linspace(-1.0, 1.0, 201), np.full(201, RADIUS_M + 0.012)])
    along = guard((0.0, 0.0, 0.0), 0.3, 0.0, distances_to(wall), RADIUS_M)
    assert not along.held
    towards = guard((0.0, 0.0, 0.3), 0.3, 0.0, distances_to(wall), RADIUS_M)
    assert towards.held and 0.0 <= towards.linear_mps < 0.3
    # Braking ends before the floor: (0.012 - 0.005) / sin(0.3) m along the heading.
    assert stopping_distance(towards.linear_mps) <= (0.012 - FLOOR_M) / math.sin(0.3) + 1e-9
    close = distances_to([[RADIUS_M + FLOOR_M / 2, 0.0]])
    assert guard((0.0, 0.0, 0.0), 0.2, 0.0, close, RADIUS_M).linear_mps == 0.0
    assert not guard((0.0, 0.0, 0.0), -0.2, 0.0, close, RADIUS_M).held
    assert not guard((0.0, 0.0, math.pi), 0.2, 0.0, close, RADIUS_M).held


def test_nearer_than_the_floor_only_an_arc_that_gains_distance_is_driven():
    """3 mm from a wall: along it is a stop (a few mm of drive error is a contact), away is on."""
    wall = np.column_stack([np.linspace(-1.0, 1.0, 401), np.full(401, RADIUS_M + 0.003)])
    assert FLOOR_M > 0.003
    assert guard((0.0, 0.0, 0.0), 0.2, 0.0, distances_to(wall), RADIUS_M).linear_mps == 0.0
    assert not guard((0.0, 0.0, -0.5), 0.2, 0.0, distances_to(wall), RADIUS_M).held
    assert not guard((0.0, 0.0, 0.0), 0.2, -1.0, distances_to(wall), RADIUS_M).held


def test_turning_on_the_spot_is_never_held_back():
    close = distances_to([[RADIUS_M + 0.001, 0.0]])
    kept = guard((0.0, 0.0, 0.0), 0.0, 1.2, close, RADIUS_M)
    assert (kept.linear_mps, kept.angular_radps, kept.held) == (0.0, 1.2, False)


def test_backing_up_moves_away_from_the_nearest_return():
    ahead, behind = [[0.3, 0.05], [2.0, 2.0]], [[-0.3, 0.0], [2.0, 2.0]]
    assert back_up_command((0.0, 0.0, 0.0), ahead, 0.1) == (-0.1, 0.0)
    assert back_up_command((0.0, 0.0, 0.0), behind, 0.1) == (0.1, 0.0)
    assert back_up_command((0.0, 0.0, math.pi), ahead, 0.1) == (0.1, 0.0)
    assert back_up_command((0.0, 0.0, 0.0), np.zeros((0, 2)), 0.1) == (0.0, 0.0)
    # Away means the gap opens: the check lets it through where driving on is stopped.
    close = distances_to(ahead[:1])
    assert not guard((0.0, 0.0, 0.0), -0.1, 0.0, close, RADIUS_M).held


def test_a_moving_return_is_kept_further_off_than_a_standing_one():
    """The same return 0.12 m beyond the stop margin ahead: standing, on; moving, a stop."""
    ahead = [[RADIUS_M + STOP_MARGIN_M + 0.12 + stopping_distance(0.2), 0.0]]
    standing = guard((0.0, 0.0, 0.0), 0.2, 0.0, distances_to(ahead), RADIUS_M)
    assert not standing.held
    moving = guard((0.0, 0.0, 0.0), 0.2, 0.0, keeping_off(distances_to(ahead), ahead),
                   RADIUS_M)
    assert moving.held and moving.linear_mps < 0.1
    assert keeping_off(distances_to(ahead), np.zeros((0, 2)))(np.zeros((1, 2)))[0] == \
        pytest.approx(ahead[0][0])
    assert MOVING_MARGIN_M > 0.12
