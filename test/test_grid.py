"""Tests of ehpf_ros.world.grid: geometry, rasterised walls, inflation."""

import numpy as np
import pytest

from ehpf_ros.world.grid import Grid, rasterise_segments, world_grid
from ehpf_ros.world.model import load_world


def test_covering_shape_and_world_cell_round_trip():
    grid = Grid.covering((-1.0, 2.0, 3.0, 4.5), 0.05)
    assert grid.shape == (50, 80) and grid.origin == (-1.0, 2.0)
    cells = np.argwhere(np.ones(grid.shape, dtype=bool))
    assert np.array_equal(grid.cell_of(grid.centre_of(cells)), cells)
    rng = np.random.default_rng(0)
    points = rng.uniform((-1.0, 2.0), (3.0, 4.5), size=(500, 2))
    centres = grid.centre_of(grid.cell_of(points))
    assert np.max(np.abs(points - centres)) <= 0.025 + 1e-12
    assert np.allclose(grid.centres()[3, 7], grid.centre_of(np.array([3, 7])))


def test_outside_points_are_outside_and_not_free():
    grid = Grid.covering((0.0, 0.0, 1.0, 1.0), 0.1)
    outside = np.array([[-0.01, 0.5], [0.5, 1.01], [1.5, -2.0]])
    assert not grid.contains(grid.cell_of(outside)).any()
    assert not grid.is_free(outside).any()
    assert grid.is_free(np.array([[0.5, 0.5]])).all()
    with pytest.raises(ValueError, match='shape'):
        grid.with_free(np.ones((3, 3), dtype=bool))


def test_rasterised_segment_marks_cells_within_half_width():
    grid = Grid.covering((0.0, 0.0, 2.0, 2.0), 0.05)
    wall = np.array([[0.5, 1.0, 1.5, 1.0]])
    drawn = rasterise_segments(grid, wall, 0.1)
    centres = grid.centres()
    x, y = centres[..., 0], centres[..., 1]
    dx = np.maximum(np.maximum(0.5 - x, x - 1.5), 0.0)
    distance = np.hypot(dx, y - 1.0)
    assert np.array_equal(~drawn.free, distance <= 0.1)
    assert (~drawn.free[:, 12:28]).sum() == 4 * 16  # centre rows y = 0.925 .. 1.075


def test_world_grid_is_the_configuration_space():
    world = load_world('two_walls')
    grid = world_grid(world, 0.05)
    centres = grid.centres().reshape(-1, 2)
    clearance = world.clearance(centres).reshape(grid.shape)
    assert np.array_equal(grid.free, clearance > world.robot_radius_m)
    bare = world_grid(world, 0.05, inflate_by_robot=False)
    assert np.array_equal(bare.free, clearance > 0.0)
    assert grid.free.sum() < bare.free.sum()
    assert grid.is_free(np.array([world.start[:2], world.goal])).all()


def test_the_mask_of_points_marks_their_cells_and_leaves_points_outside_out():
    grid = Grid.covering((0.0, 0.0, 1.0, 1.0), 0.1)
    mask = grid.mask_of(np.array([[0.05, 0.05], [0.06, 0.04], [0.95, 0.45], [1.5, 0.5],
                                  [-0.1, 0.2]]))
    assert mask.shape == grid.shape and np.count_nonzero(mask) == 2
    assert mask[0, 0] and mask[4, 9]
    assert not grid.mask_of(np.zeros((0, 2))).any()
