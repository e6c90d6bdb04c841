"""
Three attempts on the hardest worlds the backslide suite found: no attempt worse than the best.

Each world runs as the nodes run it, without ROS: the planner's navigator on the physics world
and its lidar, the optimiser's map and route evolution between attempts (its seed per attempt,
the route it kept), the world reset between attempts. The bounds are the promise, not the
figures reached: no failure after a success; in CONSERVATIVE mode no attempt longer than the
best earlier one by more than tracking noise; in EXPLORE mode none beyond the explore budget.
"""

import math

import numpy as np
import pytest

from ehpf_ros.evaluation.changing_worlds import changing_suite
from ehpf_ros.evaluation.offline import drive_attempt, world_physics
from ehpf_ros.evaluation.shortest_path import shortest_path
from ehpf_ros.evaluation.worldgen import backslide_suite
from ehpf_ros.learning.evolution import Attempt, evolve_route, NoSafeRouteError
from ehpf_ros.learning.routes import Mode
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.navigator import Navigator, NavigatorConfig
from ehpf_ros.planning.robot_model import RobotModel
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.world.model import load_world

MAX_ATTEMPT_S = 400.0  # [s] simulated, as the evaluation bench
TRACKING_NOISE = 0.01  # conservative: at most 1 % over the best earlier attempt
HARDEST = ('posts_r18_fov180_1', 'rooms_r15_fov180_2', 'trap_r22_fov270_9',
           'crossing_r20_fov180_54')


def attempts(world, mode: Mode, count: int = 3,
             after_each=None) -> list[tuple[bool, float, int]]:
    """
    Return (reached, length [m], contacts) of each attempt, run as the nodes run them.

    ``after_each(k, sensed)`` is called after attempt k with the optimiser's map as it stands.
    """
    physics, lidar = world_physics(world)
    navigator = Navigator(RobotModel.of(world), NavigatorConfig(attempts=count, route_mode=mode))
    sensed = SensedMap.for_world(world)
    memory, route, outcomes = [], None, []
    for k in range(1, count + 1):
        if k > 1:
            physics.reset()
            navigator.wait_for_route(navigator.last_stamp_s)
            navigator.begin_attempt(None if route is None else route.via_points,
                                    navigator.last_stamp_s)
        attempt = drive_attempt(navigator, physics, lidar, MAX_ATTEMPT_S,
                                lambda pose, ranges, stamp_s: sensed.add_scan(
                                    pose[:2], lidar.angles + pose[2], ranges,
                                    world.sensor.range_m, stamp_s))
        reached = navigator.state in (PlannerState.GOAL_REACHED, PlannerState.FINISHED)
        outcomes.append((reached, navigator.path.length_m, attempt.contacts))
        memory.append(Attempt(navigator.projected_points, navigator.path.points, reached))
        if after_each is not None:
            after_each(k, sensed)
        try:
            route = evolve_route(memory, sensed, world.start[:2], world.goal,
                                 world.robot_radius_m, mode, seed=k, previous=route)
        except NoSafeRouteError:
            route = None  # the optimiser publishes an empty route: the known way
    return outcomes


@pytest.fixture(scope='module')
def hardest():
    """Return the hardest worlds of the backslide suite, by name."""
    return {w.name: w for w in backslide_suite(60, 0) if w.name in HARDEST}


@pytest.mark.slow
@pytest.mark.parametrize('mode', [Mode.CONSERVATIVE, Mode.EXPLORE])
@pytest.mark.parametrize('name', HARDEST)
def test_no_attempt_is_worse_than_the_best_before_it(hardest, name, mode):
    """No failure after a success, no contact, no attempt beyond its allowance over the best."""
    allowance = TRACKING_NOISE if mode is Mode.CONSERVATIVE else \
        NavigatorConfig().explore_budget
    best = math.inf
    for k, (reached, length, contacts) in enumerate(attempts(hardest[name], mode), start=1):
        assert contacts == 0, f'attempt {k}'
        if math.isfinite(best):
            assert reached, f'attempt {k} failed after a success'
            assert length <= (1.0 + allowance) * best, f'attempt {k}: {length:.2f} m'
        if reached:
            best = min(best, length)
    assert math.isfinite(best)  # every one of these worlds is solved in attempt 1


@pytest.mark.slow
def test_a_door_shut_after_attempt_1_on_house_is_gone_round_in_attempt_2():
    """The learned way through room_2's door is shut: attempt 2 goes round through room_3."""
    world = load_world('house_door_closes')
    (reached1, _, contacts1), (reached2, length2, contacts2) = attempts(world, Mode.EXPLORE, 2)
    assert reached1 and reached2 and contacts1 == contacts2 == 0
    assert length2 >= shortest_path(world.layout(2)).length_m  # it went the long way round


@pytest.mark.slow
def test_a_shortcut_opened_after_attempt_1_on_two_walls_is_taken_unless_it_was_seen_shut():
    """
    Attempt 3 takes the gap by the goal that opened after attempt 1, unless attempt 1 saw it shut.

    two_walls_shortcut shuts a gap at each wall in attempt 1. Whether attempt 1 looks at the one
    by the goal (south-east of the second wall) is its own choice between two ends of about the
    same cost. Where it did not, a bet on the unseen gap (about 1 m of unknown space) pays:
    attempt 3 drives shorter than any way attempt 1's walls allowed. Where it saw the gap shut,
    the map rightly keeps the wall, and what is left to bet on is the north-west end of the first
    wall, which no attempt has seen and which stands: a route that bets on it costs about as
    much as the known way (2.6 to 3.2 m of unknown space at 0.5 m a metre against 1.6 m
    saved), so attempt 3 may take it and turn back where the wall comes into view, but never
    beyond the explore budget over the best attempt before it.
    """
    world = load_world('two_walls_shortcut')
    shut = np.array([2.95, 0.76]) + np.linspace(0.2, 0.8, 4)[:, None] * np.array([0.65, -0.71])
    seen_shut = []

    def look(k, sensed):
        if k == 1:
            seen_shut.append(bool((sensed.occupied_distance_at(shut) < 0.15).any()))

    outcomes = attempts(world, Mode.EXPLORE, 3, after_each=look)
    assert all(reached and contacts == 0 for reached, _, contacts in outcomes)
    best_of_attempt_1 = shortest_path(world.layout(1)).length_m
    if seen_shut[0]:
        best_before = min(outcomes[0][1], outcomes[1][1])
        assert outcomes[2][1] <= (1.0 + NavigatorConfig().explore_budget) * best_before
    else:
        assert outcomes[2][1] < best_of_attempt_1


@pytest.mark.slow
def test_a_route_round_a_new_wall_end_the_robot_does_not_fit_is_given_up_not_looped():
    """The changing suite's far door shut across the way: attempts 2 and 3 reach the goal."""
    world = next(w for w in changing_suite(18, 0)
                 if w.name == 'door_closes-far_door_r24_fov360_17')
    outcomes = attempts(world, Mode.EXPLORE, 3)
    assert all(reached and contacts == 0 for reached, _, contacts in outcomes)
