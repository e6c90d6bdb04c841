"""
Occupancy grids: world <-> cell conversion, rasterised walls, inflation by the robot radius.

Layout, written once: ``free[row, col]`` is a boolean array; row grows with y and col with x.
Cell ``(row, col)`` covers ``origin + [col, col + 1) * resolution`` in x and the same with
``row`` in y, so its centre is ``origin + (col + 0.5, row + 0.5) * resolution``. Cells are
addressed as integer arrays of shape (..., 2) holding (row, col); points as float arrays of
shape (..., 2) holding (x, y) in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import functools
import math

import numpy as np
from scipy.sparse import coo_matrix

from ehpf_ros.world.model import point_segment_distance, World

DEFAULT_RESOLUTION = 0.05  # [m/cell], the global planner's default
# The moves from a cell, one way each as (drow, dcol): to the 8 neighbours, and with the
# knight's moves to 16 (the longest way a 16-connected path takes is 2.7 % over the straight
# line, an 8-connected one 8 %).
EIGHT_CONNECTED = ((0, 1), (1, 0), (1, 1), (1, -1))
SIXTEEN_CONNECTED = EIGHT_CONNECTED + ((1, 2), (2, 1), (1, -2), (2, -1))


@dataclass(frozen=True)
class Grid:
    """A rectangular occupancy grid: resolution [m/cell], origin [m] and a boolean free mask."""

    resolution: float  # [m/cell]
    origin: tuple[float, float]  # x, y [m] of the lower-left corner of cell (0, 0)
    free: np.ndarray  # bool, shape (rows, cols)

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], resolution: float) -> Grid:
        """Return an all-free grid whose cells cover the rectangle xmin, ymin, xmax, ymax."""
        xmin, ymin, xmax, ymax = bounds
        cols = int(np.ceil((xmax - xmin) / resolution - 1e-9))
        rows = int(np.ceil((ymax - ymin) / resolution - 1e-9))
        return cls(resolution, (float(xmin), float(ymin)), np.ones((rows, cols), dtype=bool))

    @property
    def shape(self) -> tuple[int, int]:
        """Return (rows, cols)."""
        return self.free.shape

    def with_free(self, free: np.ndarray) -> Grid:
        """Return the same geometry with another free mask."""
        if free.shape != self.free.shape:
            raise ValueError(f'free mask of shape {free.shape} for a grid of {self.free.shape}')
        return replace(self, free=np.asarray(free, dtype=bool))

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Return the (row, col) cell of each (x, y) point; points outside get outside indices."""
        p = np.asarray(points, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(int)
        return np.stack([row, col], axis=-1)

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        """Return the (x, y) centre [m] of each (row, col) cell; fractional cells interpolate."""
        c = np.asarray(cells, dtype=float)
        x = self.origin[0] + (c[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (c[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def centres(self) -> np.ndarray:
        """Return the (rows, cols, 2) array of every cell centre [m]."""
        rows, cols = np.indices(self.shape)
        return self.centre_of(np.stack([rows, cols], axis=-1))

    def contains(self, cells: np.ndarray) -> np.ndarray:
        """Return whether each (row, col) cell lies inside the grid."""
        c = np.asarray(cells)
        return ((c[..., 0] >= 0) & (c[..., 0] < self.shape[0])
                & (c[..., 1] >= 0) & (c[..., 1] < self.shape[1]))

    def mask_of_cells(self, cells: np.ndarray) -> np.ndarray:
        """Return the bool (rows, cols) mask of the (row, col) cells given (outside: left out)."""
        cells = np.asarray(cells, dtype=int).reshape(-1, 2)
        cells = cells[self.contains(cells)]
        mask = np.zeros(self.shape, dtype=bool)
        mask[cells[:, 0], cells[:, 1]] = True
        return mask

    def mask_of(self, points: np.ndarray) -> np.ndarray:
        """Return the bool (rows, cols) mask of the cells holding the (x, y) points [m]."""
        return self.mask_of_cells(self.cell_of(np.asarray(points, dtype=float).reshape(-1, 2)))

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Return whether each (x, y) point falls in a free cell (outside the grid is not free)."""
        cells = self.cell_of(points)
        inside = self.contains(cells)
        result = np.zeros(inside.shape, dtype=bool)
        result[inside] = self.free[cells[inside][:, 0], cells[inside][:, 1]]
        return result


def rasterise_segments(grid: Grid, segments: np.ndarray, half_width_m) -> Grid:
    """
    Mark occupied every cell whose centre lies within its half-width of a segment.

    ``half_width_m`` is one for all segments or one per segment. With the walls' half-widths
    this draws the walls; with the robot radius added it gives the configuration space of the
    disk robot directly and exactly. Each segment is measured against the cells of its own
    bounding box only (grown by its half-width and a cell), so that a map of many short walls
    costs its walls' area, not cells times walls.
    """
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    if len(segments) == 0:
        return grid
    half = np.broadcast_to(np.asarray(half_width_m, dtype=float), (len(segments),))
    reach = half + grid.resolution
    low = grid.cell_of(np.minimum(segments[:, :2], segments[:, 2:]) - reach[:, None])
    high = grid.cell_of(np.maximum(segments[:, :2], segments[:, 2:]) + reach[:, None]) + 1
    low = np.maximum(low, 0)
    high = np.minimum(high, grid.shape)
    near = np.zeros(grid.shape, dtype=bool)
    for segment, h, (r0, c0), (r1, c1) in zip(segments, half, low, high):
        if r1 <= r0 or c1 <= c0:
            continue
        rows, cols = np.mgrid[r0:r1, c0:c1]
        centres = grid.centre_of(np.stack([rows, cols], axis=-1)).reshape(-1, 2)
        hit = point_segment_distance(centres, segment[None]).reshape(rows.shape) <= h
        near[r0:r1, c0:c1] |= hit
    return grid.with_free(grid.free & ~near)


def world_grid(world: World, resolution: float = DEFAULT_RESOLUTION,
               inflate_by_robot: bool = True) -> Grid:
    """Rasterise a whole world: walls and bounds, optionally grown by the robot radius."""
    grid = Grid.covering(world.bounds, resolution)
    half_width = world.half_widths() + (world.robot_radius_m if inflate_by_robot else 0.0)
    return rasterise_segments(grid, world.segments(include_bounds=True), half_width)


@dataclass(frozen=True)
class GridMoves:
    """
    Every move of a move set on a grid, both ways, and the CSR layout of the graph they make.

    ``heads``, ``tails`` are flat cell indices (E,), move by move of the set and for each the
    moves one way (``forward``) and then back; ``crossed`` (E, 2) the cells that a move passes
    between its ends (a diagonal cuts no corner, a knight's move crosses two cells; the head for
    a straight move); ``lengths`` in cells; ``order`` maps the CSR entries of all the moves to
    them, so that a graph is built from a new length per move without sorting.
    """

    heads: np.ndarray
    tails: np.ndarray
    crossed: np.ndarray
    lengths: np.ndarray
    forward: np.ndarray
    order: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray


@functools.lru_cache(maxsize=8)
def grid_moves(rows: int, cols: int, moves=SIXTEEN_CONNECTED) -> GridMoves:
    """Return the moves of a grid of this shape (cached: the outer walls fix it per world)."""
    index = np.arange(rows * cols).reshape(rows, cols)
    heads, tails, crossed, lengths, forward = [], [], [], [], []
    for dr, dc in moves:
        window = (slice(0, rows - dr), slice(max(0, -dc), cols - max(0, dc)))

        def shifted(r, c, window=window):
            return index[window[0].start + r:window[0].stop + r,
                         window[1].start + c:window[1].stop + c].ravel()

        if abs(dr) + abs(dc) == 1:
            between = (shifted(0, 0), shifted(0, 0))
        elif abs(dr) + abs(dc) == 2:
            between = (shifted(0, dc), shifted(dr, 0))
        else:
            mid = (int(dr / 2), int(dc / 2))
            between = (shifted(*mid), shifted(dr - mid[0], dc - mid[1]))
        head, tail = shifted(0, 0), shifted(dr, dc)
        for a, b, one_way in ((head, tail, True), (tail, head, False)):
            heads.append(a)
            tails.append(b)
            crossed.append(np.stack(between, axis=1))
            lengths.append(np.full(len(a), math.hypot(dr, dc)))
            forward.append(np.full(len(a), one_way))
    heads, tails = np.concatenate(heads), np.concatenate(tails)
    template = coo_matrix((np.arange(1, len(heads) + 1, dtype=float), (heads, tails)),
                          shape=(rows * cols, rows * cols)).tocsr()
    return GridMoves(heads, tails, np.concatenate(crossed), np.concatenate(lengths),
                     np.concatenate(forward), template.data.astype(np.int64) - 1,
                     template.indices, template.indptr)
