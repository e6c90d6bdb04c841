"""Route following's small rules: stretches end at sharp joints, the budget, the route kind."""

import math

import numpy as np
import pytest

from ehpf_ros.planning.route_following import (over_budget, route_kind, RouteKind, stretch_end,
                                               stretch_from, UNKNOWN_BET_M)

TWENTY_DEGREES = math.radians(20.0)


def test_a_stretch_runs_to_the_first_joint_sharper_than_the_limit():
    """10 degrees at via 1 is driven through, 90 degrees at via 2 is turned at."""
    bend = math.radians(10.0)
    route = np.array([[0.0, 0.0], [1.0, 0.0], [1.0 + math.cos(bend), math.sin(bend)],
                      [1.0 + math.cos(bend) - math.sin(bend), math.sin(bend) + math.cos(bend)]])
    assert stretch_end(route, 1, TWENTY_DEGREES) == 2
    assert stretch_end(route, 3, TWENTY_DEGREES) == 3  # the last via point: the goal
    assert stretch_end(route, 1, math.radians(100.0)) == 3  # nothing sharp enough: to the end
    points, last = stretch_from((0.1, 0.0), route, 1, TWENTY_DEGREES)
    assert last == 2
    np.testing.assert_allclose(points, np.vstack([[0.1, 0.0], route[1:3]]))


def test_a_repeated_via_point_is_no_joint():
    """Two via points in one place (zero length) neither end a stretch nor divide by zero."""
    route = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert stretch_end(route, 1, TWENTY_DEGREES) == 3


def test_over_budget_compares_driven_plus_the_way_on_with_the_allowance():
    """Best 10 m, budget 25 %: 12.5 m in all is the limit; without a best, never over."""
    assert not over_budget(4.0, 8.5, 10.0, 0.25)
    assert over_budget(4.0, 8.6, 10.0, 0.25)
    assert not over_budget(100.0, 100.0, math.inf, 0.25)


@pytest.mark.parametrize('unknown_m, kind', [(0.0, RouteKind.PROVEN),
                                             (UNKNOWN_BET_M, RouteKind.PROVEN),
                                             (UNKNOWN_BET_M + 0.01, RouteKind.BET)])
def test_a_route_over_unseen_space_is_a_bet(unknown_m, kind):
    """More unseen space than the threshold makes a bet; map rounding alone does not."""
    assert route_kind(unknown_m) is kind
