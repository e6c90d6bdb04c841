"""
Following a harmonic field down: sampling the potential and descending it to the sink.

A field solved by :func:`ehpf_ros.field.harmonic.solve_field` is descended from the robot along
the negative gradient of V (of ln V where the field keeps it, so that the descent is sure where
V is tiny), in continuous steps of :data:`STEP_CELLS` cells, to the sink: the segment the robot
drives. Where the gradient ties or vanishes a breadth-first walk over the free cells takes over.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ehpf_ros.field.harmonic import HarmonicField
from ehpf_ros.world.grid import Grid

STEP_CELLS = 0.5  # length of one continuous descent step [cells]
SEGMENT_SAMPLES_PER_CELL = 10  # samples per cell length when checking that a segment stays free
REL_TOL = 16 * np.finfo(float).eps  # relative difference below which two potentials tie
SNAP_CELLS = 1e-9  # fractional cell coordinates this close to an integer are snapped to it
FOUR_NEIGHBOURS = ((0, 1), (1, 0), (0, -1), (-1, 0))
EIGHT_NEIGHBOURS = FOUR_NEIGHBOURS + ((1, 1), (1, -1), (-1, 1), (-1, -1))


# --------------------------------------------------------------------------------------------
# Sampling


def potential_at(field: HarmonicField, points: np.ndarray, log: bool = False) -> np.ndarray:
    """
    Return V (``log``: the ln V that descend follows) at (x, y) points [m].

    Bilinear between the four surrounding cell centres where all four have a finite value, else
    the value of the containing cell; NaN outside valued cells. Equals the cell value at a cell
    centre. ``descend`` lowers the ``log`` value strictly at every step off plateaus.
    """
    pts = np.asarray(points, dtype=float)
    v = _descent_values(field) if log else field.potential
    rows, cols = v.shape
    res = field.grid.resolution
    fx = (pts[..., 0] - field.grid.origin[0]) / res - 0.5
    fy = (pts[..., 1] - field.grid.origin[1]) / res - 0.5
    c0, tx = _fractions(fx)
    r0, ty = _fractions(fy)
    quad = (r0 >= 0) & (c0 >= 0) & (r0 + (ty > 0) < rows) & (c0 + (tx > 0) < cols)
    r0c, c0c = np.clip(r0, 0, rows - 1), np.clip(c0, 0, cols - 1)
    r1c, c1c = np.clip(r0 + 1, 0, rows - 1), np.clip(c0 + 1, 0, cols - 1)
    v00, v01, v10, v11 = v[r0c, c0c], v[r0c, c1c], v[r1c, c0c], v[r1c, c1c]
    quad &= np.isfinite(v00 + v01 + v10 + v11)
    with np.errstate(invalid='ignore'):  # -inf * 0 at sinks; those quads are not used
        bilinear = ((1 - ty) * ((1 - tx) * v00 + tx * v01) + ty * ((1 - tx) * v10 + tx * v11))
    row, col = np.floor(fy + 0.5).astype(int), np.floor(fx + 0.5).astype(int)
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    nearest = np.where(inside, v[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)], np.nan)
    return np.where(quad, bilinear, nearest)


def _fractions(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`_fraction`: integer part and snapped fraction."""
    whole = np.floor(values)
    frac = values - whole
    up = frac > 1.0 - SNAP_CELLS
    frac = np.where((frac < SNAP_CELLS) | up, 0.0, frac)
    return (whole + up).astype(int), frac


def _fraction(value: float) -> tuple[int, float]:
    whole = math.floor(value)
    frac = value - whole
    if frac < SNAP_CELLS:
        return whole, 0.0
    if frac > 1.0 - SNAP_CELLS:
        return whole + 1, 0.0
    return whole, frac


def _descent_values(field: HarmonicField) -> np.ndarray:
    return field.potential if field.log_potential is None else field.log_potential


def _sample(v: np.ndarray, grid: Grid, x: float, y: float):
    """Return (value, gradient (gx, gy) [1/m] or None) of the cell values ``v`` at one point."""
    res = grid.resolution
    rows, cols = v.shape
    fx = (x - grid.origin[0]) / res - 0.5
    fy = (y - grid.origin[1]) / res - 0.5
    c0, tx = _fraction(fx)
    r0, ty = _fraction(fy)
    if 0 <= r0 and 0 <= c0 and r0 + (ty > 0) < rows and c0 + (tx > 0) < cols:
        r1, c1 = min(r0 + 1, rows - 1), min(c0 + 1, cols - 1)
        v00, v01, v10, v11 = v[r0, c0], v[r0, c1], v[r1, c0], v[r1, c1]
        if math.isfinite(v00 + v01 + v10 + v11):
            value = ((1 - ty) * ((1 - tx) * v00 + tx * v01)
                     + ty * ((1 - tx) * v10 + tx * v11))
            gx = ((1 - ty) * (v01 - v00) + ty * (v11 - v10)) / res
            gy = ((1 - tx) * (v10 - v00) + tx * (v11 - v01)) / res
            return value, (gx, gy)
    col = math.floor(fx + 0.5)
    row = math.floor(fy + 0.5)
    if 0 <= row < rows and 0 <= col < cols:
        return float(v[row, col]), None
    return math.nan, None


# --------------------------------------------------------------------------------------------
# Descent


def descend(field: HarmonicField, start_xy, max_steps: int | None = None) -> np.ndarray:
    """
    Return the (N, 2) polyline [m] from ``start_xy`` down the field to a sink cell centre.

    The descent follows ``field.log_potential`` where the field has it (same order as V, without
    V's ties near 1), else ``field.potential``; below, "V" is that value.

    Steps of half a cell follow the normalised negative gradient of the bilinear interpolant;
    where such a step would leave the valued (free, reachable) cells or not lower V, the path
    moves to the neighbouring cell centre of steepest descent instead (the discrete maximum
    principle: a free cell connected to a sink has a lower neighbour unless it lies on a
    plateau). On plateaus, where V ties exactly or to rounding (dead ends under Neumann
    conditions have exactly constant V), a breadth-first search leads to the nearest cell that is
    lower, so V never rises (beyond rounding) along the path and falls strictly off plateaus.

    ``max_steps`` caps the number of steps (the path may then stop short of the sink); by default
    the cap is generous enough that only a defect could reach it, and reaching it raises
    RuntimeError. Raises ValueError if the start is not in a free cell connected to a sink.
    """
    walker = _Walker(field)
    x, y = (float(v) for v in np.asarray(start_xy, dtype=float).reshape(2))
    cell = walker.cell_of(x, y)
    if not walker.is_valid(cell):
        inside = field.grid.contains(np.array(cell))
        why = ('outside the grid' if not inside else
               'not free' if not field.grid.free[cell] else 'not connected to any sink')
        raise ValueError(f'descend: start ({x:.3f}, {y:.3f}) m is in cell {cell}, {why}')
    limit = max_steps if max_steps is not None else 20 * int(walker.valid.sum()) + 100
    path = [(x, y)]
    value = walker.sample(x, y)[0]
    while len(path) - 1 < limit:
        p = path[-1]
        cell = walker.cell_of(*p)
        if walker.sinks[cell]:
            centre = walker.centre_of(cell)
            if math.dist(centre, p) > 1e-12:
                path.append(centre)
            return np.array(path)
        step = walker.gradient_step(p, value) or walker.neighbour_step(p, cell, value)
        if step is not None:
            path.append(step[0])
            value = step[1]
            continue
        path.extend(walker.plateau_exit(p, cell, value))
        value = walker.sample(*path[-1])[0]
    if max_steps is None:
        raise RuntimeError(f'descend: no sink after {limit} steps from {tuple(start_xy)}')
    return np.array(path[:limit + 1])


class _Walker:
    """The moves of one descent over a field, in scalar geometry; see :func:`descend`."""

    def __init__(self, field: HarmonicField):
        self.field = field
        self.key = _descent_values(field)  # what the descent lowers: ln V, else V
        self.valid = field.valid
        self.sinks = field.sink_mask()
        self.res = field.grid.resolution
        self.origin = (float(field.grid.origin[0]), float(field.grid.origin[1]))
        self.rows, self.cols = self.valid.shape

    def tie(self, value: float) -> float:
        return REL_TOL * abs(value) if math.isfinite(value) else 0.0

    def sample(self, x: float, y: float):
        return _sample(self.key, self.field.grid, x, y)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor((y - self.origin[1]) / self.res),
                math.floor((x - self.origin[0]) / self.res))

    def centre_of(self, cell) -> tuple[float, float]:
        return (self.origin[0] + (cell[1] + 0.5) * self.res,
                self.origin[1] + (cell[0] + 0.5) * self.res)

    def is_valid(self, cell) -> bool:
        return (0 <= cell[0] < self.rows and 0 <= cell[1] < self.cols
                and bool(self.valid[cell]))

    def gradient_step(self, p, value: float):
        """Return (point, V) one normalised gradient step down, or None."""
        _, gradient = self.sample(*p)
        if gradient is None:
            return None
        norm = math.hypot(*gradient)
        if not norm > 0.0 or not math.isfinite(norm):
            return None
        scale = STEP_CELLS * self.res / norm
        q = (p[0] - scale * gradient[0], p[1] - scale * gradient[1])
        v_q = self.sample(*q)[0]
        if not v_q < value - self.tie(value) or not self.segment_clear(p, q):
            return None
        return q, v_q

    def neighbour_step(self, p, cell, value: float):
        """Return (centre, V) of the steepest strictly lower cell around ``cell``, or None."""
        best, best_slope = None, 0.0
        for dr, dc in ((0, 0),) + EIGHT_NEIGHBOURS:
            other = (cell[0] + dr, cell[1] + dc)
            if not self.is_valid(other):
                continue
            v_other = float(self.key[other])
            if not v_other < value:  # strictly lower; centres are finitely many, so no stall
                continue
            centre = self.centre_of(other)
            distance = math.dist(centre, p)
            if distance == 0.0:
                continue
            slope = (value - v_other) / distance
            if slope > best_slope and self.segment_clear(p, centre):
                best, best_slope = (centre, v_other), slope
        return best

    def plateau_exit(self, p, cell, value: float) -> list[tuple[float, float]]:
        """
        Return cell centres from near ``p`` to the nearest cell lower than ``value`` or a sink.

        The route starts at the lowest cell centre around ``p`` (so that V does not rise beyond
        rounding), then runs through cells that tie with ``value`` (a plateau); should rounding
        have left no exit from it, through any valued cells, so that the descent terminates.
        """
        v = np.where(self.valid, self.key, np.inf)
        first, first_value = cell, float(v[cell])
        for dr, dc in EIGHT_NEIGHBOURS:
            other = (cell[0] + dr, cell[1] + dc)
            if (self.is_valid(other) and v[other] < first_value
                    and self.segment_clear(p, self.centre_of(other))):
                first, first_value = other, float(v[other])
        target = self.sinks | (v < value)
        flat = v <= value + self.tie(value)
        route = _breadth_first(first, target, flat) or _breadth_first(first, target, self.valid)
        if route is None:  # pragma: no cover - the start's component always holds a sink
            raise RuntimeError(f'descend: no way to a sink from cell {first}')
        centres = [self.centre_of(c) for c in route]
        return centres[1:] if math.dist(centres[0], p) <= 1e-12 else centres

    def segment_clear(self, p, q) -> bool:
        """
        Whether the segment p-q stays in valued cells.

        An exact grid traversal (Amanatides and Woo); passing through a cell corner needs both
        cells beside the corner, so the path never cuts the corner of an obstacle.
        """
        ux, uy = (p[0] - self.origin[0]) / self.res, (p[1] - self.origin[1]) / self.res
        dx, dy = (q[0] - p[0]) / self.res, (q[1] - p[1]) / self.res
        row, col = math.floor(uy), math.floor(ux)
        end = self.cell_of(*q)
        if not (self.is_valid((row, col)) and self.is_valid(end)):
            return False
        step_c, step_r = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
        t_x = ((col + (dx > 0)) - ux) / dx if dx != 0.0 else math.inf
        t_y = ((row + (dy > 0)) - uy) / dy if dy != 0.0 else math.inf
        dt_x = abs(1.0 / dx) if dx != 0.0 else math.inf
        dt_y = abs(1.0 / dy) if dy != 0.0 else math.inf
        for _ in range(abs(end[0] - row) + abs(end[1] - col) + 2):
            if (row, col) == end or min(t_x, t_y) > 1.0:
                return True
            if abs(t_x - t_y) <= 1e-12:  # through a corner
                if not (self.is_valid((row, col + step_c)) and self.is_valid((row + step_r, col))):
                    return False
                row, col, t_x, t_y = row + step_r, col + step_c, t_x + dt_x, t_y + dt_y
            elif t_x < t_y:
                col, t_x = col + step_c, t_x + dt_x
            else:
                row, t_y = row + step_r, t_y + dt_y
            if not self.is_valid((row, col)):
                return False
        return (row, col) == end


def _breadth_first(start, target: np.ndarray, passable: np.ndarray):
    """Return the 4-connected cell route from start to the nearest target cell, or None."""
    rows, cols = passable.shape
    parent = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if target[cell] and cell != start:
            route = []
            while cell is not None:
                route.append(cell)
                cell = parent[cell]
            return route[::-1]
        for dr, dc in FOUR_NEIGHBOURS:
            other = (cell[0] + dr, cell[1] + dc)
            if (0 <= other[0] < rows and 0 <= other[1] < cols and other not in parent
                    and (passable[other] or target[other])):
                parent[other] = cell
                queue.append(other)
    return None
