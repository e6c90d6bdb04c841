"""Tests of ehpf_ros.field.global_field: Masoud's full-knowledge baseline."""

import numpy as np
import pytest

from ehpf_ros.field.global_field import configuration_grid, densify, plan_global
from ehpf_ros.field.harmonic import ObstacleCondition
from ehpf_ros.world.grid import world_grid
from ehpf_ros.world.model import load_world


@pytest.fixture(scope='module')
def two_walls():
    return load_world('two_walls')


@pytest.fixture(scope='module')
def neumann_plan(two_walls):
    return plan_global(two_walls)


def test_two_walls_path_runs_from_start_to_goal(two_walls, neumann_plan):
    path = neumann_plan.path
    res = neumann_plan.field.grid.resolution
    assert np.allclose(path[0], two_walls.start[:2])
    assert np.linalg.norm(path[-1] - np.array(two_walls.goal)) <= res
    straight = np.linalg.norm(np.array(two_walls.goal) - np.array(two_walls.start[:2]))
    assert straight <= neumann_plan.length_m < 1.6 * straight
    assert np.isclose(neumann_plan.length_m,
                      np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def test_two_walls_path_is_collision_free_for_the_disk(two_walls, neumann_plan):
    dense = densify(neumann_plan.path, 0.005)
    clearance = two_walls.clearance(dense)
    res = neumann_plan.field.grid.resolution
    # Cell centres of the C-space are >= radius from the walls; points inside a free cell can
    # be at most half a cell diagonal nearer.
    assert clearance.min() >= two_walls.robot_radius_m - res / np.sqrt(2)
    assert np.isclose(neumann_plan.min_clearance_m,
                      clearance.min() - two_walls.robot_radius_m, atol=0.01)
    assert neumann_plan.field.grid.is_free(dense).all()


def test_margin_buys_clearance_and_dirichlet_keeps_away_from_walls(two_walls, neumann_plan):
    margin = plan_global(two_walls, margin_m=0.1)
    assert margin.min_clearance_m >= 0.1 - 0.05 / np.sqrt(2)
    dirichlet = plan_global(two_walls, obstacles=ObstacleCondition.DIRICHLET)
    # The paper's point: Neumann paths hug obstacles, Dirichlet ones keep off them.
    assert dirichlet.min_clearance_m > neumann_plan.min_clearance_m + 0.05


def test_configuration_grid_matches_world_grid(two_walls):
    assert np.array_equal(configuration_grid(two_walls).free, world_grid(two_walls).free)


def test_blocked_start_is_refused(two_walls):
    with pytest.raises(ValueError, match='start cell'):
        plan_global(two_walls, margin_m=2.0)


def test_densify_keeps_the_polyline():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]])
    dense = densify(path, 0.1)
    assert np.allclose(dense[0], path[0]) and np.allclose(dense[-1], path[-1])
    assert np.max(np.linalg.norm(np.diff(dense, axis=0), axis=1)) <= 0.1 + 1e-12
    assert np.isclose(np.sum(np.linalg.norm(np.diff(dense, axis=0), axis=1)), 1.5)
