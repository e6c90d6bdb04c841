"""
Masoud's full-knowledge baseline: one harmonic field over the whole world, descended once.

The world is rasterised into its configuration space (walls grown by their half-widths plus
the robot radius), the start cell is the source (V = 1) and the goal cell the sink (V = 0). The
paper notes that Neumann paths run close to the obstacles; the C-space keeps every cell centre of
the path at least one robot radius from the walls, and ``margin_m`` adds clearance on top.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ehpf_ros.field.descent import descend
from ehpf_ros.field.harmonic import HarmonicField, ObstacleCondition, solve_field
from ehpf_ros.world.grid import DEFAULT_RESOLUTION, Grid, rasterise_segments
from ehpf_ros.world.model import path_length, World


@dataclass(frozen=True)
class GlobalPlan:
    """A path over the whole world and the field it came from."""

    path: np.ndarray  # (N, 2) [m], from the start to the goal cell centre
    length_m: float  # polyline length [m]
    min_clearance_m: float  # robot edge to wall surface over the path [m]
    solve_ms: float  # wall time of the field solve [ms]
    field: HarmonicField


def configuration_grid(world: World, resolution: float = DEFAULT_RESOLUTION,
                       margin_m: float = 0.0) -> Grid:
    """
    Return the world's C-space grid: free cells farther than radius + margin from every wall.

    With ``margin_m`` = 0 this is exactly ``grid.world_grid(world, resolution)``.
    """
    half_width = world.half_widths() + world.robot_radius_m + margin_m
    return rasterise_segments(Grid.covering(world.bounds, resolution),
                              world.segments(include_bounds=True), half_width)


def plan_global(world: World, resolution: float = DEFAULT_RESOLUTION,
                obstacles: ObstacleCondition = ObstacleCondition.NEUMANN,
                margin_m: float = 0.0) -> GlobalPlan:
    """Plan from the world's start to its goal on a single harmonic field (Masoud's planner)."""
    grid = configuration_grid(world, resolution, margin_m)
    start_xy = np.array(world.start[:2])
    goal_xy = np.array(world.goal)
    cells = {name: grid.cell_of(xy) for name, xy in (('start', start_xy), ('goal', goal_xy))}
    for name, cell in cells.items():
        if not (grid.contains(cell) and grid.free[tuple(cell)]):
            raise ValueError(f'{world.name}: the {name} cell {tuple(int(i) for i in cell)} is '
                             f'not free in the C-space at {resolution} m/cell')
    sources = np.zeros(grid.shape, dtype=bool)
    sinks = np.zeros(grid.shape, dtype=bool)
    sources[tuple(cells['start'])] = True
    sinks[tuple(cells['goal'])] = True
    started = time.perf_counter()
    field = solve_field(grid, sources, sinks, obstacles)
    solve_ms = (time.perf_counter() - started) * 1e3
    if field.unreachable[tuple(cells['start'])]:
        raise ValueError(f'{world.name}: the goal cannot be reached from the start in the '
                         f'C-space at {resolution} m/cell')
    path = descend(field, start_xy)
    length = path_length(path)
    clearance = float(world.clearance(densify(path, resolution / 4)).min()) - world.robot_radius_m
    return GlobalPlan(path, length, clearance, solve_ms, field)


def densify(path: np.ndarray, spacing_m: float) -> np.ndarray:
    """Return the polyline with points inserted so that no gap exceeds ``spacing_m``."""
    pieces = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        count = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing_m)))
        t = np.arange(1, count + 1)[:, None] / count
        pieces.append(a + t * (b - a))
    return np.vstack(pieces)
