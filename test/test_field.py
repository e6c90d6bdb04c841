"""Tests of ehpf_ros.field.harmonic: the discrete Laplace solve and the descent."""

import logging
import math

from conftest import load_bench
import numpy as np
import pytest

from ehpf_ros.field import harmonic as field_module
from ehpf_ros.field.descent import descend, potential_at
from ehpf_ros.field.harmonic import ObstacleCondition, solve_field
from ehpf_ros.world.grid import Grid

RES = 0.05  # [m/cell]
NEIGHBOURS = ((0, 1), (1, 0), (0, -1), (-1, 0))


def cluttered(n=40, seed=0, density=0.25):
    """Return (grid, sources, sinks) on a random grid; source and sink cells kept free."""
    rng = np.random.default_rng(seed)
    free = rng.random((n, n)) > density
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sources[2, 3] = True
    sinks[n - 3, n - 2] = True
    free |= sources | sinks
    return Grid(RES, (0.0, 0.0), free), sources, sinks


def neighbour_values(v, free, obstacles):
    """Return, per cell, the list-like stack of neighbour values (NaN for dropped neighbours)."""
    rows, cols = v.shape
    out = np.full((4, rows, cols), np.nan)
    for k, (dr, dc) in enumerate(NEIGHBOURS):
        padded = np.full((rows + 2, cols + 2), np.nan)
        inner = np.where(free, v, 1.0 if obstacles is ObstacleCondition.DIRICHLET else np.nan)
        padded[1:-1, 1:-1] = inner
        if obstacles is ObstacleCondition.DIRICHLET:
            padded[0, :] = padded[-1, :] = padded[:, 0] = padded[:, -1] = 1.0
        out[k] = padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
    return out


def residual(f, obstacles=ObstacleCondition.NEUMANN):
    """Return |sum over kept neighbours (V_n - V_c)| on the unknown cells."""
    v = f.potential
    values = neighbour_values(v, f.grid.free, obstacles)
    unknown = f.valid & ~f.sources & ~f.sinks
    total = np.nansum(values - v[None], axis=0)
    return np.abs(total[unknown])


@pytest.mark.parametrize('obstacles', list(ObstacleCondition))
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_residual_bounds_and_no_interior_extremum(obstacles, seed):
    grid, sources, sinks = cluttered(40, seed)
    f = solve_field(grid, sources, sinks, obstacles)
    assert residual(f, obstacles).max() < 1e-9
    v = f.potential[f.valid]
    assert v.min() >= 0.0 and v.max() <= 1.0
    values = neighbour_values(f.potential, grid.free, obstacles)
    unknown = f.valid & ~f.sources & ~f.sinks
    highest = np.max(np.nan_to_num(values, nan=-np.inf), axis=0)[unknown]
    lowest = np.min(np.nan_to_num(values, nan=np.inf), axis=0)[unknown]
    centre = f.potential[unknown]
    assert np.all(centre <= highest + 1e-12) and np.all(centre >= lowest - 1e-12)
    assert f.potential[sources].max() == 1.0 and f.potential[sinks].max() == 0.0


@pytest.mark.parametrize('obstacles', list(ObstacleCondition))
def test_agrees_with_red_black_sor(obstacles):
    bench = load_bench('field_bench')
    for seed in (4, 5):
        grid, sources, sinks = cluttered(20, seed, density=0.2)
        f = solve_field(grid, sources, sinks, obstacles)
        sor, _, converged = bench.red_black_sor(grid.free, sources, sinks, obstacles,
                                                tolerance=1e-11, max_seconds=20.0)
        assert converged
        assert np.max(np.abs(sor[f.valid] - f.potential[f.valid])) < 1e-6


def test_tiny_potentials_have_full_relative_accuracy():
    # Strip of 4 unknown rows between sink rows, source column at x = 0, Neumann far end: the
    # exact discrete solution is a sum of separable modes cosh(a_k (X + 1/2 - x)) sin(pi k j / 5)
    # and falls to ~1e-32, where a normwise-accurate solver would return noise.
    length = 120
    free = np.ones((6, length + 1), dtype=bool)
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sinks[0, :] = sinks[-1, :] = True
    sources[1:-1, 0] = True
    f = solve_field(Grid(RES, (0.0, 0.0), free), sources, sinks)
    j = np.arange(1, 5)
    x = np.arange(length + 1)
    exact = np.zeros((4, length + 1))
    for k in range(1, 5):
        c_k = 2 / 5 * np.sin(np.pi * k * j / 5).sum()
        a_k = math.acosh(2 - math.cos(np.pi * k / 5))
        mode = (np.exp(-a_k * x) * (1 + np.exp(-2 * a_k * (length + 0.5 - x)))
                / (1 + math.exp(-2 * a_k * (length + 0.5))))
        exact += c_k * np.sin(np.pi * k * j / 5)[:, None] * mode[None, :]
    assert exact.min() < 1e-30
    assert np.max(np.abs(f.potential[1:-1] - exact) / exact) < 1e-10
    path = descend(f, f.grid.centre_of(np.array([2, length])))
    assert f.sinks[tuple(f.grid.cell_of(path[-1]))]


def perfect_maze(cells=10, seed=0):
    """Return the free mask of a spanning-tree maze: 1-wide corridors, many dead ends."""
    rng = np.random.default_rng(seed)
    free = np.zeros((2 * cells + 1, 2 * cells + 1), dtype=bool)
    seen = np.zeros((cells, cells), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    free[1, 1] = True
    while stack:
        r, c = stack[-1]
        options = [(r + dr, c + dc) for dr, dc in NEIGHBOURS
                   if 0 <= r + dr < cells and 0 <= c + dc < cells and not seen[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        nr, nc = options[rng.integers(len(options))]
        seen[nr, nc] = True
        free[2 * nr + 1, 2 * nc + 1] = True
        free[r + nr + 1, c + nc + 1] = True
        stack.append((nr, nc))
    return free


def check_descent(f, start_cell):
    """Descend from a cell centre; return the path after checking every promised property."""
    grid = f.grid
    path = descend(f, grid.centre_of(np.array(start_cell)))
    assert f.sinks[tuple(grid.cell_of(path[-1]))]
    assert np.allclose(path[-1], grid.centre_of(grid.cell_of(path[-1])))
    # Never in a non-free cell: densely sampled segments stay in valued cells.
    t = np.linspace(0.0, 1.0, 41)[:, None, None]
    dense = (path[:-1][None] + t * (path[1:] - path[:-1])[None]).reshape(-1, 2)
    assert grid.is_free(dense).all() and np.isfinite(potential_at(f, dense)).all()
    # ln V (what the descent follows: the order of V, without V's ties near 1) never rises
    # beyond rounding, and falls strictly except on plateaus (cells with no 4-neighbour lower
    # than themselves by more than rounding). V itself never rises beyond rounding either.
    key = potential_at(f, path, log=True)
    with np.errstate(invalid='ignore'):
        rise = np.nan_to_num(np.diff(key), nan=0.0)  # -inf to -inf at a zero plateau
    slack = 64 * np.finfo(float).eps * np.abs(np.nan_to_num(key[:-1], neginf=0.0))
    assert np.all(rise <= slack)
    assert np.all(np.diff(potential_at(f, path)) <= 1e-12)
    followed = f.potential if f.log_potential is None else f.log_potential
    values = neighbour_values(followed, grid.free, ObstacleCondition.NEUMANN)
    lowest = np.min(np.nan_to_num(values, nan=np.inf), axis=0)
    for k in np.flatnonzero(rise >= 0):
        cell = tuple(grid.cell_of(path[k]))
        own = followed[cell]
        assert lowest[cell] >= own - 1e-9 * abs(own), (start_cell, k)
    return path


@pytest.mark.parametrize('log_space', [False, True])
def test_descent_reaches_the_sink_from_every_cell_of_a_maze(log_space):
    free = perfect_maze(10, seed=3)
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sources[1, 1] = True
    sinks[-2, -2] = True
    f = solve_field(Grid(RES, (0.0, 0.0), free), sources, sinks, log_space=log_space)
    assert not f.unreachable.any()
    assert (f.log_potential is None) != log_space
    plateau_steps = 0
    for cell in np.argwhere(f.valid):
        path = check_descent(f, tuple(cell))
        plateau_steps += int(np.sum(np.diff(potential_at(f, path, log=True)) >= 0))
    assert plateau_steps > 0  # dead ends of a perfect maze are exact plateaus under Neumann


def test_descent_reaches_the_sink_from_every_cell_of_a_cluttered_grid():
    grid, sources, sinks = cluttered(30, seed=7, density=0.2)
    f = solve_field(grid, sources, sinks)
    lengths = [len(check_descent(f, tuple(cell))) for cell in np.argwhere(f.valid)[::3]]
    assert min(lengths) >= 2


def test_descent_uses_the_interpolated_gradient_in_open_space():
    free = np.ones((40, 40), dtype=bool)
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sources[5, 5] = True
    sinks[34, 34] = True
    f = solve_field(Grid(RES, (0.0, 0.0), free), sources, sinks)
    path = check_descent(f, (5, 5))
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    # Continuous half-cell steps, not cell-to-cell moves, make up most of the path, and the
    # path along the diagonal of a symmetric field is nearly straight.
    assert np.mean(np.isclose(steps, 0.5 * RES)) > 0.8
    straight = np.linalg.norm(path[-1] - path[0])
    assert np.sum(steps) < 1.05 * straight


def test_mirror_symmetric_world_gives_mirror_symmetric_field():
    rng = np.random.default_rng(11)
    half = rng.random((31, 15)) > 0.25
    free = np.hstack([half, np.ones((31, 1), dtype=bool), half[:, ::-1]])
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sources[1, 15] = True
    sinks[29, 15] = True
    free |= sources | sinks
    free[:, 15] = True
    for obstacles in ObstacleCondition:
        f = solve_field(Grid(RES, (0.0, 0.0), free), sources, sinks, obstacles)
        v = f.potential
        assert np.array_equal(np.isnan(v), np.isnan(v[:, ::-1]))
        assert np.nanmax(np.abs(v - v[:, ::-1])) < 1e-12


def test_unreachable_cells_are_reported_and_refused():
    free = np.ones((20, 20), dtype=bool)
    free[:, 10] = False  # a wall cuts the grid in two
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sources[5, 2] = True
    sources[5, 15] = True  # this source is on the side without a sink
    sinks[15, 2] = True
    f = solve_field(Grid(RES, (0.0, 0.0), free), sources, sinks)
    assert f.unreachable.sum() == 20 * 9
    assert np.array_equal(f.unreachable[:, 11:], np.ones((20, 9), dtype=bool))
    assert np.isnan(f.potential[:, 10:]).all() and np.isfinite(f.potential[:, :10]).all()
    with pytest.raises(ValueError, match='not connected'):
        descend(f, f.grid.centre_of(np.array([5, 15])))
    with pytest.raises(ValueError, match='not free'):
        descend(f, f.grid.centre_of(np.array([5, 10])))


def test_dirichlet_obstacles_hold_the_potential_up_near_walls():
    free = np.ones((40, 40), dtype=bool)
    free[10:30, 18:22] = False  # a block in the middle
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sources[2, 2] = True
    sinks[37, 37] = True
    grid = Grid(RES, (0.0, 0.0), free)
    neumann = solve_field(grid, sources, sinks, ObstacleCondition.NEUMANN)
    dirichlet = solve_field(grid, sources, sinks, ObstacleCondition.DIRICHLET)
    beside = np.zeros_like(free)
    beside[10:30, 17] = beside[10:30, 22] = True  # free cells touching the block
    assert dirichlet.potential[beside].min() > 0.9
    assert neumann.potential[beside].max() < 0.9
    # Dirichlet walls push the field up everywhere: only the sink stays low.
    assert np.nanmedian(dirichlet.potential) > 0.95 > np.nanmedian(neumann.potential)
    path = descend(dirichlet, grid.centre_of(np.array([2, 2])))
    assert dirichlet.sinks[tuple(grid.cell_of(path[-1]))]


def test_bad_inputs_raise_clear_errors():
    grid, sources, sinks = cluttered(10, 0)
    with pytest.raises(ValueError, match='no sink'):
        solve_field(grid, sources, np.zeros_like(sinks))
    with pytest.raises(ValueError, match='both source and sink'):
        solve_field(grid, sources, sinks | sources)
    with pytest.raises(ValueError, match='shape'):
        solve_field(grid, sources[:5], sinks)


def test_superlu_fallback_gives_the_same_field(monkeypatch):
    grid, sources, sinks = cluttered(30, 9)
    fast = solve_field(grid, sources, sinks)
    monkeypatch.setattr(field_module, 'qdldl', None)
    slow = solve_field(grid, sources, sinks)
    assert np.array_equal(fast.valid, slow.valid)
    assert np.max(np.abs(fast.potential[fast.valid] - slow.potential[slow.valid])) < 1e-12


def test_the_fallback_is_told_to_the_caller_not_logged(monkeypatch, caplog):
    """Without qdldl solver_notice names SuperLU for the caller to log; field.py logs nothing."""
    monkeypatch.setattr(field_module, 'qdldl', object())  # as if installed
    assert field_module.solver_notice() is None
    grid, sources, sinks = cluttered(30, 9)
    monkeypatch.setattr(field_module, 'qdldl', None)
    with caplog.at_level(logging.DEBUG):
        solve_field(grid, sources, sinks)
    assert caplog.records == []
    assert 'SuperLU' in field_module.solver_notice()
    assert 'qdldl' in field_module.solver_notice()


def test_large_grids_use_the_reduced_factorisation(monkeypatch):
    grid, sources, sinks = cluttered(30, 10)
    reused = solve_field(grid, sources, sinks)
    monkeypatch.setattr(field_module, 'REUSE_MAX_CELLS', 100)
    fresh = solve_field(grid, sources, sinks)
    assert np.max(np.abs(reused.potential[reused.valid] - fresh.potential[fresh.valid])) < 1e-12


def test_max_steps_cuts_the_path():
    grid, sources, sinks = cluttered(30, 12, density=0.1)
    f = solve_field(grid, sources, sinks)
    full = descend(f, grid.centre_of(np.array([2, 3])))
    short = descend(f, grid.centre_of(np.array([2, 3])), max_steps=5)
    assert len(full) > 6 and len(short) == 6
    assert np.allclose(short, full[:6])


def test_log_potential_orders_cells_where_v_rounds_to_one():
    # Dirichlet walls and a sink at one end of a long corridor: 1 - V decays exponentially, V
    # rounds to exactly 1 over most of the corridor, ln V (from the complementary solve) does not.
    free = np.zeros((7, 202), dtype=bool)
    free[1:6, 1:201] = True
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    sinks[3, 1] = True
    f = solve_field(Grid(RES, (0.0, 0.0), free), sources, sinks, ObstacleCondition.DIRICHLET)
    assert np.sum(f.potential == 1.0) > 300
    centre_row = f.log_potential[3, 1:201]
    assert np.all(np.diff(centre_row) > 0.0) and centre_row[-1] < 0.0
    assert np.allclose(np.exp(f.log_potential[f.valid]), f.potential[f.valid], rtol=0, atol=1e-15)
    path = check_descent(f, (3, 199))
    assert np.all(np.diff(potential_at(f, path, log=True)) < 0.0)  # no plateau step at all
    assert len(path) < 1.2 * 198 / 0.5
