"""Tests of local_problem.py: REP 117 cleaning, the beam sweep, the local problem of one scan."""

import numpy as np
import pytest

from ehpf_ros.grid import Grid
from ehpf_ros.local_planner import cast_rays, wall_outlines
from ehpf_ros.local_problem import clean_ranges, ScanError, sweep

DEGREE = np.pi / 180.0
FULL_CIRCLE = np.arange(360) * DEGREE  # 360 beams, 1 degree apart
RANGE = 1.5  # [m]


def square_grid(half_width_m=2.0, resolution=0.05):
    """Return an all-free grid centred on the origin."""
    return Grid.covering((-half_width_m, -half_width_m, half_width_m, half_width_m), resolution)


def distance_from_origin(grid):
    """Return the distance [m] of every cell centre from the origin."""
    c = grid.centres()
    return np.hypot(c[..., 0], c[..., 1])


def test_clean_ranges_follows_rep_117():
    """NaN, negative and too-short readings are invalid; inf and too-long ones are no return."""
    raw = np.array([np.nan, -1.0, 0.01, 0.5, 1.5, 7.0, np.inf, -np.inf])
    cleaned = clean_ranges(raw, range_min=0.05, range_max=1.5)
    assert np.isnan(cleaned[[0, 1, 2, 7]]).all()
    assert cleaned[3] == 0.5
    assert np.isposinf(cleaned[[4, 5, 6]]).all()


def test_inf_beams_sweep_exactly_to_the_range():
    """With no return at all, the swept cells are the cells whose centre is within the range."""
    grid = square_grid()
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, np.full(360, np.inf), RANGE)
    d = distance_from_origin(grid)
    assert swept.hits.shape == (0, 2)
    assert swept.free.sum() == (d < RANGE).sum() == 2828
    assert not (swept.free & (d >= RANGE)).any()


def test_nan_beams_sweep_nothing():
    """Invalid beams leave their wedges unknown, apart from the sensor's own cell."""
    grid = square_grid()
    ranges = np.full(360, np.inf)
    ranges[80:101] = np.nan  # beams 80..100 degrees invalid
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    c = grid.centres()
    theta = np.degrees(np.arctan2(c[..., 1], c[..., 0]))
    d = distance_from_origin(grid)
    between = (theta > 79.0) & (theta < 101.0) & (d > 0.1)
    assert not (swept.free & between).any()
    assert (swept.free & (d < 1.4) & ~between).sum() > 2000


def test_cells_behind_a_hit_are_not_swept():
    """A wall across the beams: nothing at or behind it is free, the space in front is."""
    grid = square_grid()
    edges = wall_outlines(np.array([[1.0, -2.0, 1.0, 2.0]]), 0.1)  # surface at x = 0.95
    ranges = cast_rays(edges, (0.0, 0.0), FULL_CIRCLE, RANGE)
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    c = grid.centres()
    assert not (swept.free & (c[..., 0] > 0.95)).any()
    front = (c[..., 0] > 0.0) & (c[..., 0] < 0.9) & (np.abs(c[..., 1]) < 0.5)
    assert swept.free[front].all()
    assert np.allclose(swept.hits[:, 0], 0.95)
    assert len(swept.hits) == np.isfinite(ranges).sum()


def test_a_wall_seen_end_on_leaves_the_cells_beside_it_unswept():
    """Only the thin end face returns; the cells along the wall's flanks stay unknown."""
    grid = square_grid()
    edges = wall_outlines(np.array([[0.5, 0.0, 1.3, 0.0]]), 0.1)  # end face at x = 0.45
    ranges = cast_rays(edges, (0.0, 0.0), FULL_CIRCLE, RANGE)
    assert np.isfinite(ranges).sum() == 13  # beams -6 .. +6 degrees hit the end face
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    c = grid.centres()
    # Cells touching the flanks past the first 0.2 m, where the passing beams diverge from them.
    beside = (c[..., 0] > 0.65) & (c[..., 0] < 1.3) & (np.abs(c[..., 1]) < 0.1)
    assert beside.sum() == 52
    assert not swept.free[beside].any()
    # Farther out sideways the beams that passed the wall did sweep.
    clear = (c[..., 0] > 0.5) & (c[..., 0] < 1.3) & (np.abs(c[..., 1]) > 0.2) \
        & (np.abs(c[..., 1]) < 0.4)
    assert swept.free[clear].all()


def test_wedges_between_sparse_beams_are_swept_to_the_shorter_range():
    """With 181 beams over 180 degrees, a hit shortens both wedges on its sides."""
    grid = square_grid(3.2)
    angles = np.linspace(-90.0, 90.0, 181) * DEGREE
    ranges = np.full(181, np.inf)
    ranges[90] = 1.0  # straight ahead
    swept = sweep(grid, (0.0, 0.0), angles, ranges, 3.0)
    c = grid.centres()
    theta = np.degrees(np.arctan2(c[..., 1], c[..., 0]))
    d = distance_from_origin(grid)
    assert not (swept.free & (np.abs(theta) < 1.0) & (d > 1.0)).any()
    assert swept.free[(np.abs(theta) > 1.2) & (np.abs(theta) < 80) & (d < 2.9)].all()
    assert not (swept.free & (c[..., 0] < -0.05)).any()  # behind a 180 degree sensor


def test_malformed_scans_raise_scan_error():
    """Empty scans and ranges whose length disagrees with the angles raise ScanError."""
    grid = square_grid()
    with pytest.raises(ScanError):
        sweep(grid, (0.0, 0.0), np.array([]), np.array([]), RANGE)
    with pytest.raises(ScanError):
        sweep(grid, (0.0, 0.0), FULL_CIRCLE, np.full(359, np.inf), RANGE)
