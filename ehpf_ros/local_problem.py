"""
One scan -> the local problem: the swept region, the inflated obstacles, the frontier arcs.

Beams follow REP 117 once cleaned (:func:`clean_ranges`): a finite range is a return (a hit),
``+inf`` is no return within the sensor range, NaN is an invalid reading. Angles are in radians
(REP 103): ``angles_body`` are relative to the robot heading, ``angles_world`` include the yaw.

Only space that the beams actually swept counts as seen. The wedge between two adjacent beams
is swept up to the SHORTER of their two ranges (an ``inf`` beam counts as the sensor range, a NaN
beam as zero), so that thin things seen between two beams, such as a wall seen end-on, leave the
cells beside them unknown rather than free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehpf_ros.grid import Grid

# A gap between two angularly adjacent beams wider than this many typical beam increments is
# outside the field of view (the back of a 180 degree sensor), not a wedge that was swept.
MAX_WEDGE_INCREMENTS = 1.5


class ScanError(ValueError):
    """A malformed scan: no beams, or ranges and angles that disagree in length or shape."""


@dataclass(frozen=True)
class Swept:
    """What one scan saw on a grid: the swept cells and the world points of the returns."""

    free: np.ndarray  # bool (rows, cols): cells swept by the beams strictly before any hit
    hits: np.ndarray  # float (H, 2): world x, y [m] of every return within the range


def clean_ranges(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """
    Return the ranges with REP 117 meanings made explicit: NaN invalid, +inf no return.

    NaN, negative and below-``range_min`` readings become NaN (invalid: nothing is known along
    that beam); ``+inf`` and readings at or beyond ``range_max`` become ``+inf`` (the beam saw
    nothing up to its range). Every other reading is a return at that distance [m].
    """
    r = np.array(ranges, dtype=float, copy=True).reshape(-1)
    with np.errstate(invalid='ignore'):
        invalid = np.isnan(r) | (r < max(range_min, 0.0)) | (r == -np.inf)
        no_return = ~invalid & (r >= range_max)
    r[invalid] = np.nan
    r[no_return] = np.inf
    return r


def check_scan(angles: np.ndarray, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return angles and ranges as 1-D float arrays, or raise :class:`ScanError`."""
    a = np.asarray(angles, dtype=float)
    r = np.asarray(ranges, dtype=float)
    if a.ndim != 1 or r.ndim != 1:
        raise ScanError(f'angles and ranges must be 1-D, got shapes {a.shape} and {r.shape}')
    if len(a) == 0:
        raise ScanError('the scan has no beams')
    if len(a) != len(r):
        raise ScanError(f'{len(r)} ranges for {len(a)} beam angles')
    if not np.all(np.isfinite(a)):
        raise ScanError('beam angles must be finite')
    return a, r


def hit_points(origin_xy, angles_world: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Return the (H, 2) world points [m] of the finite returns, in beam order."""
    a, r = check_scan(angles_world, ranges)
    hit = np.isfinite(r)
    x0, y0 = float(origin_xy[0]), float(origin_xy[1])
    return np.stack([x0 + r[hit] * np.cos(a[hit]), y0 + r[hit] * np.sin(a[hit])], axis=-1)


def wedge_bounds(angles_world: np.ndarray, ranges: np.ndarray, range_max: float):
    """
    Return the wedges between angularly adjacent beams and how far each was swept.

    Returns ``(start, width, bound)``: for wedge k, the angle [rad] of its first beam in
    [0, 2 pi), its angular width [rad], and the radius [m] it is swept to (the shorter of its
    two beams; ``inf`` counts as ``range_max``, NaN as 0). Gaps wider than
    :data:`MAX_WEDGE_INCREMENTS` typical increments (outside the field of view) get bound 0.
    """
    a, r = check_scan(angles_world, ranges)
    reach = np.where(np.isnan(r), 0.0, np.minimum(r, range_max))
    order = np.argsort(np.mod(a, 2.0 * np.pi), kind='stable')
    start = np.mod(a[order], 2.0 * np.pi)
    reach = reach[order]
    width = np.mod(np.roll(start, -1) - start, 2.0 * np.pi)
    if len(start) == 1:
        return start, np.zeros(1), np.zeros(1)
    increment = np.median(width[width > 0.0]) if np.any(width > 0.0) else 0.0
    bound = np.minimum(reach, np.roll(reach, -1))
    bound[width > MAX_WEDGE_INCREMENTS * increment] = 0.0
    return start, width, bound


def sweep(grid: Grid, origin_xy, angles_world: np.ndarray, ranges: np.ndarray,
          range_max: float) -> Swept:
    """
    Return the cells of ``grid`` that one scan swept, and the scan's hit points.

    A cell is swept when its centre lies inside a wedge between two adjacent beams and closer
    than that wedge's bound (the shorter of the two ranges), and, next to a return, short of the
    hit by half a cell diagonal so that the cell holding a hit is never swept. ``ranges`` are
    cleaned REP 117 ranges (:func:`clean_ranges`): ``inf`` beams sweep to ``range_max``, NaN
    beams sweep nothing. The cell holding the sensor is swept if any beam is valid.
    """
    a, r = check_scan(angles_world, ranges)
    r = np.where(np.isfinite(r) & (r >= range_max), np.inf, r)
    hits = hit_points(origin_xy, a, r)
    free = np.zeros(grid.shape, dtype=bool)
    start, _, bound = wedge_bounds(a, r, range_max)
    # Pull hit-bounded wedges in by half a cell diagonal: the cell that holds a hit stays unseen.
    hit_margin = grid.resolution * np.sqrt(0.5)
    sorted_r = r[np.argsort(np.mod(a, 2.0 * np.pi), kind='stable')]
    wedge_hit = np.isfinite(sorted_r) | np.isfinite(np.roll(sorted_r, -1))
    bound = np.where(wedge_hit, bound - hit_margin, bound)

    # Only the cells inside the range's bounding box can be swept: work on that window.
    lo = grid.cell_of(np.asarray(origin_xy, float) - range_max)
    hi = grid.cell_of(np.asarray(origin_xy, float) + range_max) + 1
    lo = np.clip(lo, 0, grid.shape)
    hi = np.clip(hi, 0, grid.shape)
    if np.any(hi <= lo):
        return Swept(free, hits)
    res = grid.resolution
    dx = grid.origin[0] + (np.arange(lo[1], hi[1]) + 0.5) * res - float(origin_xy[0])
    dy = grid.origin[1] + (np.arange(lo[0], hi[0]) + 0.5) * res - float(origin_xy[1])
    dx, dy = np.broadcast_arrays(dx[None, :], dy[:, None])
    radius = np.hypot(dx, dy)
    theta = np.mod(np.arctan2(dy, dx), 2.0 * np.pi)
    wedge = np.searchsorted(start, theta, side='right') - 1  # -1 wraps to the last wedge
    window = radius < bound[wedge]
    origin_cell = grid.cell_of(np.asarray(origin_xy, float))
    if grid.contains(origin_cell) and np.any(~np.isnan(r)):
        window[origin_cell[0] - lo[0], origin_cell[1] - lo[1]] = True
    free[lo[0]:hi[0], lo[1]:hi[1]] = window
    return Swept(free, hits)
