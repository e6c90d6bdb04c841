"""
The map the scans have built: every cell of a world-sized grid is unknown, free or occupied.

Layout, written once: ``state[row, col]`` is a ``uint8`` array of :class:`CellState` values on
the geometry of a :class:`ehpf_ros.world.grid.Grid` (row grows with y, col with x; the grid's own
``free`` mask is not used), and ``seen_s[row, col]`` the stamp [s] of the last scan that saw the
cell as it is (hit it if occupied, swept it if free; NaN: never). A swept cell becomes FREE
unless it is OCCUPIED, a cell holding a return becomes OCCUPIED.

The newer observation wins, both ways. A cell seen free that now holds a return is occupied at
once, unless the return is of a body in motion: a recent scan saw through where it stands
(:class:`ehpf_ros.learning.moving_returns.MovingReturns`); what moves is not mapped. An occupied
cell is freed only on evidence that what was there has gone: a beam of a later scan passed through
the returns it held (:func:`contradicted`), crossing the surface they trace steeply and reaching
well beyond it. A beam that grazes a standing wall, or passes the silhouette of a post, runs along
the surface there, and a beam that hit the surface stops at it, so neither frees a cell of a wall
that stands (and a static world maps as it did when evidence only ever raised a cell). Merging two
maps takes each cell from the one that saw it last.

The configuration space of the disk robot comes from the distance [m] to the nearest obstacle:
a return kept in an occupied cell (the centre of an occupied cell that holds none, as in a map
set cell by cell), or the edge of the grid (the world's outer walls lie on its border, so the
edge counts as an obstacle surface even before it has been seen). A cell is *blocked* when that
distance from its centre is at most robot radius + margin. :meth:`SensedMap.obstacle_distance`
measures cell centre to occupied cell centre (a distance transform), within half a cell diagonal
of the distance to the returns; it decides most cells, and the rest are measured.

Beside the cells the map keeps the returns themselves (:class:`Returns`, one per
:data:`RETURN_RESOLUTION_M` cell, to the millimetre): the planner's look at the known geometry
(:class:`ehpf_ros.planning.known_geometry.KnownGeometry`) reads walls finer than a cell, and a
cell is freed when the returns in it are contradicted. The memory file keeps them with the
cells and their times.
"""

from __future__ import annotations

import base64
import math
import zlib
from enum import IntEnum
from typing import Any, Callable

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ehpf_ros.learning.moving_returns import MovingReturns
from ehpf_ros.world.grid import DEFAULT_RESOLUTION, Grid
from ehpf_ros.world.model import World
from ehpf_ros.world.scan import clean_ranges, sweep

ROUNDING_M = 1e-9  # [m] beyond the floating-point error of a distance on the map
STATE_ENCODING = 'zlib+base64/uint8'  # how :meth:`SensedMap.to_dict` stores the state array
RETURN_RESOLUTION_M = 0.025  # [m] returns closer than this are kept once (:class:`Returns`)
# A kept return is contradicted (:func:`contradicted`) by a later beam that crosses the surface
# it was seen on, as far as the returns of the neighbouring beams (:func:`surface_ends`),
# at MIN_INCIDENCE_RAD or more, and reaches BEYOND_M further; never one within CONFIRM_M of a
# return of the same scan.
SURFACE_M = 0.06  # [m]
OBLIQUE_SURFACE_M = 0.15  # [m]
OBLIQUE_CROSSING_RAD = math.radians(25.0)  # [rad]
OBLIQUE_TURN_RAD = math.radians(10.0)  # [rad]
BEYOND_M = 0.15  # [m]
MIN_INCIDENCE_RAD = math.radians(30.0)  # [rad]
CONFIRM_M = 0.03  # [m]
BEARING_TOLERANCE_RAD = 1e-9  # [rad]
RETURNS_ENCODING = 'zlib+base64/float64'  # how :meth:`SensedMap.to_dict` stores the returns
SEEN_ENCODING = 'zlib+base64/float64'  # and the time each cell was last seen


class CellState(IntEnum):
    """What the scans know about a cell; larger values win when evidence is combined."""

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2


class Returns:
    """
    The returns of the scans, one per small cell, gathered scan by scan, with their surface.

    Scans overlap, so most returns fall where earlier ones did: the first return in each
    ``resolution_m`` cell is kept, in the order seen, so that the record grows with the walls
    seen, and adding a scan costs what its new returns do, not what all those kept do. Each
    keeps the ends of the bits of surface it was seen on (:func:`surface_ends`).
    """

    def __init__(self, resolution_m: float = RETURN_RESOLUTION_M):
        self.resolution_m = resolution_m
        self._index: dict[int, int] = {}  # cell key -> row of the return kept in it
        self._rows = np.zeros((0, 6))  # x, y, then both ends' x, y [m]; grows by doubling
        self._count = 0
        self.revision = 0  # counts the changes to the points kept

    def add(self, hits, ends=None) -> np.ndarray:
        """
        Keep the returns (K, 2) [m] that fall in a cell with none kept yet, and their ends.

        A return that falls in a cell with one kept gives it the ends it lacks: a surface seen
        edge-on first and face-on later is known by its face. Returns the returns kept anew.
        """
        hits = np.asarray(hits, dtype=float).reshape(-1, 2)
        if not len(hits):
            return hits
        ends = (np.full((len(hits), 4), np.nan) if ends is None
                else np.asarray(ends, dtype=float).reshape(len(hits), 4))
        new, known, rows = [], [], []
        for i, key in enumerate(self._keys(hits).tolist()):
            row = self._index.get(key)
            if row is None:
                self._index[key] = self._count + len(new)
                new.append(i)
            elif row < self._count:  # kept before this call, not earlier in it
                known.append(i)
                rows.append(row)
        if known:
            rows = np.array(rows)
            for side in (slice(2, 4), slice(4, 6)):
                lacking = np.isnan(self._rows[rows, side.start]) \
                    & ~np.isnan(ends[known, side.start - 2])
                self._rows[rows[lacking], side] = ends[np.array(known)[lacking],
                                                       side.start - 2:side.stop - 2]
        if new:
            if self._count + len(new) > len(self._rows):
                grown = np.zeros((max(2 * len(self._rows), self._count + len(new)), 6))
                grown[:self._count] = self._rows[:self._count]
                self._rows = grown
            self._rows[self._count:self._count + len(new)] = np.hstack([hits[new], ends[new]])
            self._count += len(new)
            self.revision += 1
        return hits[new]

    def kept(self, points) -> np.ndarray:
        """Return the bool mask over :attr:`points` of the rows that are the points (K, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        mask = np.zeros(self._count, dtype=bool)
        for key, point in zip(self._keys(points).tolist(), points):
            row = self._index.get(key)
            if row is not None and np.array_equal(self._rows[row, :2], point):
                mask[row] = True
        return mask

    def _keys(self, points: np.ndarray) -> np.ndarray:
        cells = np.floor(points / self.resolution_m).astype(np.int64)
        return (cells[:, 0] << 32) + cells[:, 1]  # one integer per cell (|index| < 2**31)

    def remove(self, drop: np.ndarray) -> int:
        """Forget the kept returns where the bool mask ``drop`` (over :attr:`points`) is True."""
        drop = np.asarray(drop, dtype=bool)
        if not drop.any():
            return 0
        kept = self.rows[~drop].copy()
        self._rows, self._count = kept, len(kept)
        self._index = {key: row for row, key in enumerate(self._keys(kept[:, :2]).tolist())}
        self.revision += 1
        return int(np.count_nonzero(drop))

    @property
    def rows(self) -> np.ndarray:
        """Return the kept returns (H, 6): x, y [m], then the x, y [m] of both surface ends."""
        return self._rows[:self._count]

    @property
    def points(self) -> np.ndarray:
        """Return the kept returns (H, 2) [m]."""
        return self.rows[:, :2]

    @property
    def ends(self) -> np.ndarray:
        """Return the (H, 2, 2) ends [m] of the kept returns' bits of surface (NaN: none)."""
        return self.rows[:, 2:].reshape(-1, 2, 2)

    def __len__(self) -> int:
        """Return the number of returns kept."""
        return self._count


def surface_ends(origin_xy, hits: np.ndarray) -> np.ndarray:
    """
    Return for each return of a scan from ``origin_xy`` (K, 2, in beam order) its surface's ends.

    A return's surface runs to the return of each neighbouring beam closer than
    :data:`SURFACE_M`, or than :data:`OBLIQUE_SURFACE_M` where the chord crosses the beams at
    :data:`OBLIQUE_CROSSING_RAD` or more and runs on within :data:`OBLIQUE_TURN_RAD` of a chord
    beside it: ``ends[i, 0]`` is the one before, ``ends[i, 1]`` the one after, NaN where there
    is none (a wall's end, the edge of what was seen, a lone return).
    """
    hits = np.asarray(hits, dtype=float).reshape(-1, 2)
    ends = np.full((len(hits), 2, 2), np.nan)
    if len(hits) < 2:
        return ends
    chord = hits[1:] - hits[:-1]
    length = np.hypot(*chord.T)
    # Seen obliquely a surface spreads neighbouring returns apart; a jump in range from one
    # body to another runs along the beams, so a longer chord must cross them steeply.
    beam = 0.5 * (hits[1:] + hits[:-1]) - np.asarray(origin_xy, dtype=float).reshape(1, 2)
    with np.errstate(invalid='ignore', divide='ignore'):
        crossing = np.abs(beam[:, 0] * chord[:, 1] - beam[:, 1] * chord[:, 0]) / (
            np.hypot(*beam.T) * length)
    oblique = (length < OBLIQUE_SURFACE_M) & (crossing >= math.sin(OBLIQUE_CROSSING_RAD))
    # ... and run on straight: in line with a chord beside it (not across a corner's mouth).
    with np.errstate(invalid='ignore', divide='ignore'):
        unit = chord / length[:, None]
    straight = np.zeros(len(chord), dtype=bool)
    in_line = np.abs(np.sum(unit[1:] * unit[:-1], axis=1)) >= math.cos(OBLIQUE_TURN_RAD)
    in_line &= oblique[1:] & oblique[:-1]
    straight[1:] |= in_line
    straight[:-1] |= in_line
    close = (length < SURFACE_M) | (oblique & straight)
    ends[1:, 0][close] = hits[:-1][close]
    ends[:-1, 1][close] = hits[1:][close]
    return ends


def contradicted(points: np.ndarray, ends: np.ndarray, origin_xy, angles_world: np.ndarray,
                 ranges: np.ndarray, range_max: float, hits: np.ndarray) -> np.ndarray:
    """
    Return which kept returns (H, 2) [m] the beams of a scan from ``origin_xy`` passed through.

    ``ends`` (H, 2, 2) are the ends of each return's bits of surface (:func:`surface_ends`),
    ``ranges`` cleaned REP 117 ranges (NaN invalid, ``inf`` no return up to ``range_max``),
    ``hits`` (K, 2) the scan's own returns. A return is contradicted by a beam that crosses one
    of its bits of surface at :data:`MIN_INCIDENCE_RAD` or more and reaches :data:`BEYOND_M`
    beyond. A bit of a standing convex body lies inside it, so a beam that crosses it hit the
    body first; a bit of a standing wall lies on it. A return without a bit of surface (a lone
    return), or within :data:`CONFIRM_M` of a return of this scan, is never contradicted.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    result = np.zeros(len(points), dtype=bool)
    angles = np.asarray(angles_world, dtype=float).reshape(-1)
    reach = np.where(np.isnan(ranges), -np.inf,
                     np.minimum(np.asarray(ranges, dtype=float).reshape(-1), range_max))
    if not len(points) or not np.any(np.isfinite(reach)):
        return result
    origin = np.asarray(origin_xy, dtype=float).reshape(2)
    rho = np.hypot(*(points - origin).T)
    near = np.flatnonzero((rho + BEYOND_M < np.max(reach)) & np.any(np.isfinite(
        np.asarray(ends)[:, :, 0]), axis=1))
    if not len(near):
        return result
    two_pi = 2.0 * np.pi
    order = np.argsort(np.mod(angles, two_pi), kind='stable')
    sorted_angles = np.mod(angles[order], two_pi)
    p = np.repeat(points[near], 2, axis=0)  # each return's two bits of surface
    e = np.asarray(ends)[near].reshape(-1, 2)
    owner = np.repeat(near, 2)
    real = np.isfinite(e[:, 0])
    p, e, owner = p[real], e[real], owner[real]
    phi_p = np.arctan2(p[:, 1] - origin[1], p[:, 0] - origin[0])
    span = np.mod(np.arctan2(e[:, 1] - origin[1], e[:, 0] - origin[0]) - phi_p + np.pi,
                  two_pi) - np.pi
    # The first beam at or after the bit's lower bearing crosses the bit if within its span
    # (a beam through the return itself included, whatever the rounding of its bearing).
    low = np.mod(phi_p + np.minimum(span, 0.0) - BEARING_TOLERANCE_RAD, two_pi)
    j = order[np.mod(np.searchsorted(sorted_angles, low), len(order))]
    inside = np.mod(angles[j] - low, two_pi) <= np.abs(span) + 2.0 * BEARING_TOLERANCE_RAD
    u = np.stack([np.cos(angles[j]), np.sin(angles[j])], axis=-1)
    chord = e - p
    length = np.hypot(*chord.T)
    denominator = u[:, 0] * chord[:, 1] - u[:, 1] * chord[:, 0]
    to_p = p - origin
    with np.errstate(divide='ignore', invalid='ignore'):
        along = (to_p[:, 0] * chord[:, 1] - to_p[:, 1] * chord[:, 0]) / denominator
        steep = np.abs(denominator) / length >= math.sin(MIN_INCIDENCE_RAD)
    through = inside & steep & (along > 0.0) & (reach[j] > along + BEYOND_M)
    candidates = np.unique(owner[through])
    hits = np.asarray(hits, dtype=float).reshape(-1, 2)
    if len(candidates) and len(hits):
        seen_again = cKDTree(hits).query(points[candidates], distance_upper_bound=CONFIRM_M)[0]
        candidates = candidates[~np.isfinite(seen_again)]
    result[candidates] = True
    return result


class SensedMap:
    """The accumulated scan evidence on a world-sized grid (see the module docstring)."""

    def __init__(self, grid: Grid, state: np.ndarray | None = None,
                 seen_s: np.ndarray | None = None):
        self.grid = grid
        if state is None:
            state = np.full(grid.shape, CellState.UNKNOWN, dtype=np.uint8)
        state = np.asarray(state)
        if state.shape != grid.shape:
            raise ValueError(f'state of shape {state.shape} for a grid of {grid.shape}')
        if state.size and int(state.max()) > CellState.OCCUPIED:
            raise ValueError(f'state holds {int(state.max())}, not a CellState')
        self.state = state.astype(np.uint8, copy=True)
        if seen_s is None:
            seen_s = np.full(grid.shape, np.nan)
        seen_s = np.asarray(seen_s, dtype=float)
        if seen_s.shape != grid.shape:
            raise ValueError(f'seen_s of shape {seen_s.shape} for a grid of {grid.shape}')
        self.seen_s = seen_s.copy()
        self.returns = Returns()  # the returns of the scans added, not only their cells
        self.forgotten = 0  # kept returns contradicted by later beams, over the map's life
        self.motion = MovingReturns()  # the recent scans, to leave out returns that moved
        # Derived from the occupied cells; kept while ``state`` (public) shows the same ones.
        self._cached_occupied: np.ndarray | None = None
        self._distance_cache: np.ndarray | None = None
        self._tree_cache: cKDTree | None = None
        self._obstacle_tree_cache: cKDTree | None = None
        self._obstacle_tree_revision = -1  # the returns' revision the obstacle tree holds

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float],
                 resolution: float = DEFAULT_RESOLUTION) -> SensedMap:
        """Return an all-unknown map whose cells cover xmin, ymin, xmax, ymax."""
        return cls(Grid.covering(bounds, resolution))

    @classmethod
    def for_world(cls, world: World, resolution: float = DEFAULT_RESOLUTION) -> SensedMap:
        """Return an all-unknown map covering the world's bounds."""
        return cls.covering(world.bounds, resolution)

    # --- evidence ---------------------------------------------------------------------------

    @property
    def latest_s(self) -> float:
        """Return the stamp [s] of the latest scan added, -inf while there is none."""
        seen = self.seen_s[np.isfinite(self.seen_s)]
        return float(seen.max()) if seen.size else -math.inf

    def add_scan(self, pose_xy, angles_world: np.ndarray, ranges: np.ndarray,
                 range_max: float, stamp_s: float | None = None,
                 noise_std_m: float = 0.0) -> int:
        """
        Integrate one scan taken at ``pose_xy``; return how many cells changed state.

        ``angles_world`` [rad] already include the robot's yaw; ``ranges`` [m] follow REP 117
        (NaN invalid, ``+inf`` or ``>= range_max`` no return); ``stamp_s`` is when it was taken
        (None: one second after the latest scan added, 0 for the first), ``noise_std_m`` [m]
        the standard deviation of the ranges' noise, as read. The swept cells come
        from :func:`ehpf_ros.world.scan.sweep`; every return of what stands (not of what moves,
        :class:`ehpf_ros.learning.moving_returns.MovingReturns`) marks its cell OCCUPIED, and an
        occupied cell whose returns this scan contradicts (:func:`contradicted`) becomes FREE.
        """
        if stamp_s is None:
            stamp_s = max(self.latest_s + 1.0, 0.0)
        ranges = clean_ranges(ranges, 0.0, range_max)
        swept = sweep(self.grid, pose_xy, angles_world, ranges, range_max)
        moving = self.motion.classify(pose_xy, angles_world, ranges, range_max, stamp_s,
                                      noise_std_m)
        moving_hits = moving[np.isfinite(ranges) & (ranges < range_max)]
        standing = swept.hits[~moving_hits]
        update = np.where(swept.free, np.uint8(CellState.FREE), np.uint8(CellState.UNKNOWN))
        update[self.grid.mask_of(standing)] = CellState.OCCUPIED
        drop = contradicted(self.returns.points, self.returns.ends, pose_xy, angles_world, ranges,
                            range_max, swept.hits)
        left = self.motion.left_behind(stamp_s, swept.hits[moving_hits], standing)
        if len(left):
            drop |= self.returns.kept(left)
        freed = self._forget(drop, update, stamp_s)
        self.motion.kept(stamp_s, self.returns.add(standing, surface_ends(pose_xy, standing)))
        changed = freed + self._raise_to(update)
        # Seen as it stands now: hit, or swept and free (an occupied cell swept without being
        # contradicted keeps the time it was last hit). A scan placed late ages no cell.
        seen = (update == CellState.OCCUPIED) | ((update == CellState.FREE) & self.free)
        self.seen_s[seen] = np.fmax(self.seen_s[seen], stamp_s)
        return changed

    def _forget(self, drop: np.ndarray, update: np.ndarray, stamp_s: float) -> int:
        """Drop contradicted returns; free the occupied cells left with none, unless hit now."""
        if not drop.any():
            return 0
        emptied = self.grid.mask_of(self.returns.points[drop])
        self.forgotten += self.returns.remove(drop)
        emptied &= ~self._holding_returns() & (update != CellState.OCCUPIED) & self.occupied
        self.state[emptied] = CellState.FREE
        self.seen_s[emptied] = stamp_s
        return int(np.count_nonzero(emptied))

    def _holding_returns(self) -> np.ndarray:
        """Return the bool (rows, cols) mask of cells holding a kept return."""
        return self.grid.mask_of(self.returns.points)

    def merge(self, other: SensedMap) -> int:
        """
        Combine another map of the same geometry into this one; return the cells changed.

        Each cell takes the state of the map that saw it last; where neither has a time, or
        both the same, the larger state (occupied over free over unknown). The returns of both
        are kept where their cell ends up occupied.
        """
        if not self.same_geometry(other):
            raise ValueError(f'cannot merge a map of {other.grid.shape} cells at '
                             f'{other.grid.resolution} m from {other.grid.origin} into one of '
                             f'{self.grid.shape} at {self.grid.resolution} m from '
                             f'{self.grid.origin}')
        mine, theirs = self.seen_s, other.seen_s
        with np.errstate(invalid='ignore'):
            take = (theirs > mine) | (np.isnan(mine) & ~np.isnan(theirs))
            keep = (mine > theirs) | (~np.isnan(mine) & np.isnan(theirs))
        merged = np.where(take, other.state,
                          np.where(keep, self.state, np.maximum(self.state, other.state)))
        changed = int(np.count_nonzero(merged != self.state))
        self.state = merged.astype(np.uint8)
        self.seen_s = np.fmax(mine, theirs)
        self.returns.add(other.returns.points, other.returns.ends)
        cells = self.grid.cell_of(self.returns.points)
        inside = self.grid.contains(cells)
        stale = np.zeros(len(cells), dtype=bool)
        stale[inside] = self.state[cells[inside, 0], cells[inside, 1]] != CellState.OCCUPIED
        self.returns.remove(stale)
        return changed

    def _raise_to(self, update: np.ndarray) -> int:
        merged = np.maximum(self.state, update)
        changed = int(np.count_nonzero(merged != self.state))
        if changed:
            self.state = merged
        return changed

    def _check_cache(self):
        occupied = self.occupied
        if self._cached_occupied is None or not np.array_equal(occupied, self._cached_occupied):
            self._cached_occupied = occupied
            self._distance_cache = None
            self._tree_cache = None
            self._obstacle_tree_cache = None

    # --- masks ------------------------------------------------------------------------------

    @property
    def unknown(self) -> np.ndarray:
        """Return the bool (rows, cols) mask of cells no scan has seen."""
        return self.state == CellState.UNKNOWN

    @property
    def free(self) -> np.ndarray:
        """Return the bool (rows, cols) mask of cells a beam has swept and no return lies in."""
        return self.state == CellState.FREE

    @property
    def occupied(self) -> np.ndarray:
        """Return the bool (rows, cols) mask of cells holding a return."""
        return self.state == CellState.OCCUPIED

    def obstacle_distance(self) -> np.ndarray:
        """
        Return the (rows, cols) distance [m] of every cell centre to the nearest obstacle cell.

        Measured to the occupied cells' centres and the grid's edge: within half a cell
        diagonal of :meth:`distance_at` at the centre, which measures to the returns.
        """
        self._check_cache()
        if self._distance_cache is None:
            res = self.grid.resolution
            rows, cols = self.grid.shape
            row, col = np.indices(self.grid.shape)
            # Distance from the cell centre to the grid's edge: the outer walls.
            edge = res * np.minimum(np.minimum(row + 0.5, rows - row - 0.5),
                                    np.minimum(col + 0.5, cols - col - 0.5))
            if self.occupied.any():
                edge = np.minimum(edge, res * ndimage.distance_transform_edt(~self.occupied))
            self._distance_cache = edge
        return self._distance_cache

    def near_occupied(self, distance_m: float) -> np.ndarray:
        """
        Return the cells whose centre lies nearer than ``distance_m`` [m] to an occupied one's.

        What thresholding :meth:`obstacle_distance` below ``distance_m`` gives without the
        grid's edge, at the cost of one shifted copy of the occupied cells per offset within the
        disk (a binary dilation by the disk, which scipy's takes several times as long for) rather
        than of a distance transform of the whole grid.
        """
        reach = max(0, int(math.ceil(distance_m / self.grid.resolution)))
        rows, cols = np.mgrid[-reach:reach + 1, -reach:reach + 1]
        # As the distance transform measures: the resolution times the root of a whole number.
        within = self.grid.resolution * np.sqrt((rows ** 2 + cols ** 2).astype(float)) \
            < distance_m
        occupied = self.occupied
        n_rows, n_cols = occupied.shape
        near = np.zeros((n_rows + 2 * reach, n_cols + 2 * reach), dtype=bool)
        for row, col in zip(rows[within] + reach, cols[within] + reach):
            near[row:row + n_rows, col:col + n_cols] |= occupied
        return near[reach:reach + n_rows, reach:reach + n_cols]

    def distance_at(self, points: np.ndarray) -> np.ndarray:
        """Return the exact distance [m] of each (x, y) point to the nearest obstacle."""
        return self.distance_function()(points)

    def _occupied_tree(self) -> cKDTree | None:
        """Return a k-d tree of the occupied cells' centres, None while there is none."""
        self._check_cache()
        if self._tree_cache is None and self._cached_occupied.any():
            self._tree_cache = cKDTree(self.grid.centre_of(np.argwhere(self._cached_occupied)))
        return self._tree_cache

    def _obstacle_tree(self) -> cKDTree | None:
        """
        Return a k-d tree of the obstacles, None while there is none.

        The obstacles are the returns kept in occupied cells, and the centre of each occupied
        cell that holds none (a map restored without its returns, or one set cell by cell).
        """
        self._check_cache()
        if self._obstacle_tree_revision != self.returns.revision:
            self._obstacle_tree_cache = None
        if self._obstacle_tree_cache is None and self._cached_occupied.any():
            self._obstacle_tree_revision = self.returns.revision
            points = self.returns.points
            cells = self.grid.cell_of(points)
            inside = self.grid.contains(cells)
            holding = np.zeros(self.grid.shape, dtype=bool)
            holding[cells[inside, 0], cells[inside, 1]] = True
            kept = np.zeros(len(points), dtype=bool)
            kept[inside] = self._cached_occupied[cells[inside, 0], cells[inside, 1]]
            bare = self.grid.centre_of(np.argwhere(self._cached_occupied & ~holding))
            self._obstacle_tree_cache = cKDTree(np.vstack([points[kept], bare]))
        return self._obstacle_tree_cache

    def occupied_distance_at(self, points: np.ndarray) -> np.ndarray:
        """Return the distance [m] of each (x, y) point to the nearest occupied cell's centre."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        tree = self._occupied_tree()
        return np.full(len(p), np.inf) if tree is None else tree.query(p)[0]

    def distance_function(self) -> Callable[[np.ndarray], np.ndarray]:
        """
        Return :meth:`distance_at` frozen on the current obstacles, for many calls in a row.

        The function measures from the returns in occupied cells (and the centres of occupied
        cells that hold none; a k-d tree) and from the grid's edge, and does not notice later
        changes to the map.
        """
        tree = self._obstacle_tree()
        xmin, ymin = self.grid.origin
        rows, cols = self.grid.shape
        xmax = xmin + cols * self.grid.resolution
        ymax = ymin + rows * self.grid.resolution

        def distance(points: np.ndarray) -> np.ndarray:
            p = np.asarray(points, dtype=float).reshape(-1, 2)
            edge = np.minimum(np.minimum(p[:, 0] - xmin, xmax - p[:, 0]),
                              np.minimum(p[:, 1] - ymin, ymax - p[:, 1]))
            return edge if tree is None else np.minimum(edge, tree.query(p)[0])

        return distance

    def blocked(self, robot_radius: float, margin: float) -> np.ndarray:
        """
        Return the cells whose centre lies within ``robot_radius + margin`` [m] of an obstacle.

        Measured as :meth:`distance_at` does (the grid's edge included); :meth:`obstacle_distance`
        decides all cells but those within half a cell diagonal of the limit, which are measured.
        """
        return within_limit(
            self.obstacle_distance(), robot_radius + margin,
            self.grid.resolution * math.sqrt(0.5) + ROUNDING_M,
            lambda unsure: self.distance_function()(self.grid.centre_of(np.argwhere(unsure))))

    def passable(self, robot_radius: float, margin: float, allow_unknown: bool) -> np.ndarray:
        """Return the cells a route may cross: not blocked, and FREE unless unknown is allowed."""
        blocked = self.blocked(robot_radius, margin)
        if allow_unknown:
            return ~blocked
        return self.free & ~blocked

    def state_at(self, points: np.ndarray) -> np.ndarray:
        """Return the :class:`CellState` value of each (x, y) point; outside reads OCCUPIED."""
        cells = self.grid.cell_of(np.asarray(points, dtype=float))
        inside = self.grid.contains(cells)
        result = np.full(inside.shape, CellState.OCCUPIED, dtype=np.uint8)
        result[inside] = self.state[cells[inside][:, 0], cells[inside][:, 1]]
        return result

    def recall(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return whether each (x, y) point was seen free, and whether occupied (outside: so)."""
        state = self.state_at(points)
        return state == CellState.FREE, state == CellState.OCCUPIED

    def counts(self) -> dict[str, int]:
        """Return the number of cells in each state, by lower-case state name."""
        values = np.bincount(self.state.ravel(), minlength=len(CellState))
        return {s.name.lower(): int(values[s]) for s in CellState}

    # --- identity and serialisation ---------------------------------------------------------

    def same_geometry(self, other: SensedMap) -> bool:
        """Return whether both maps have the same cells (resolution, origin, shape)."""
        return (self.grid.resolution == other.grid.resolution
                and tuple(self.grid.origin) == tuple(other.grid.origin)
                and self.grid.shape == other.grid.shape)

    def __eq__(self, other: object) -> bool:
        """Return whether both maps have the same geometry and the same state in every cell."""
        if not isinstance(other, SensedMap):
            return NotImplemented
        return self.same_geometry(other) and np.array_equal(self.state, other.state)

    __hash__ = None  # mutable

    def copy(self) -> SensedMap:
        """Return an independent copy, its returns included."""
        copy = SensedMap(self.grid, self.state, self.seen_s)
        copy.returns.add(self.returns.points, self.returns.ends)
        copy.forgotten = self.forgotten
        copy.motion = self.motion.copy()
        return copy

    def to_dict(self) -> dict[str, Any]:
        """
        Return a JSON-ready dict: geometry as numbers, arrays zlib-compressed in base64.

        ``state`` holds the cells, ``seen_s`` when each was last seen (NaN never), ``returns``
        the kept returns (H rows of :attr:`Returns.rows`), each little-endian.
        """
        return {'resolution': float(self.grid.resolution),
                'origin': [float(v) for v in self.grid.origin],
                'shape': [int(v) for v in self.grid.shape],
                'encoding': STATE_ENCODING,
                'state': _pack(self.state.astype('<u1')),
                'seen_encoding': SEEN_ENCODING,
                'seen_s': _pack(self.seen_s.astype('<f8')),
                'returns_encoding': RETURNS_ENCODING,
                'returns': _pack(self.returns.rows.astype('<f8'))}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SensedMap:
        """Rebuild a map from :meth:`to_dict`; raise ValueError on anything malformed."""
        try:
            resolution = float(data['resolution'])
            origin = (float(data['origin'][0]), float(data['origin'][1]))
            rows, cols = (int(v) for v in data['shape'])
            encoding = data['encoding']
            packed = base64.b64decode(data['state'], validate=True)
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ValueError(f'malformed sensed map: {error!r}') from error
        if encoding != STATE_ENCODING:
            raise ValueError(f"sensed map encoding '{encoding}', expected '{STATE_ENCODING}'")
        if not (resolution > 0.0 and rows > 0 and cols > 0):
            raise ValueError(f'sensed map geometry {resolution} m, {rows} x {cols} is invalid')
        try:
            raw = zlib.decompress(packed)
        except zlib.error as error:
            raise ValueError(f'sensed map state does not decompress: {error}') from error
        if len(raw) != rows * cols:
            raise ValueError(f'sensed map state holds {len(raw)} cells, expected {rows * cols}')
        state = np.frombuffer(raw, dtype=np.uint8).reshape(rows, cols)
        grid = Grid(resolution, origin, np.ones((rows, cols), dtype=bool))
        # A map written before the times and returns were kept has neither: never seen, none.
        seen = _unpack(data, 'seen_s', 'seen_encoding', SEEN_ENCODING, '<f8', rows * cols)
        returns = _unpack(data, 'returns', 'returns_encoding', RETURNS_ENCODING, '<f8', None)
        if returns is not None:
            if len(returns) % 6:
                raise ValueError(f'sensed map returns hold {len(returns)} numbers, not rows '
                                 'of 6')
            returns = returns.reshape(-1, 6)
        sensed = cls(grid, state, None if seen is None else seen.reshape(rows, cols))
        if returns is not None:
            sensed.returns.add(returns[:, :2], returns[:, 2:])
        return sensed


def within_limit(bound: np.ndarray, limit, slack_m: float,
                 measure: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """
    Return where a distance [m] is at most ``limit`` [m], measured where a bound leaves it open.

    ``bound`` is a cheap distance known to lie within ``slack_m`` of the true one (a cell
    centre's to the occupied cells' centres, :meth:`SensedMap.obstacle_distance`); ``measure``
    maps the bool mask of the places it leaves undecided to their true distances, in the mask's
    order.
    """
    limit = np.broadcast_to(limit, bound.shape)
    within = bound + slack_m <= limit
    unsure = ~within & (bound - slack_m <= limit)
    if unsure.any():
        within[unsure] = measure(unsure) <= limit[unsure]
    return within


def _pack(array: np.ndarray) -> str:
    return base64.b64encode(zlib.compress(np.ascontiguousarray(array).tobytes(), 6)).decode(
        'ascii')


def _unpack(data: dict, key: str, encoding_key: str, encoding: str, dtype: str,
            count: int | None) -> np.ndarray | None:
    """Return the array ``data[key]`` (None without it); raise ValueError if malformed."""
    if key not in data:
        return None
    if data.get(encoding_key) != encoding:
        raise ValueError(f"sensed map {key} encoding {data.get(encoding_key)!r}, expected "
                         f"'{encoding}'")
    try:
        raw = zlib.decompress(base64.b64decode(data[key], validate=True))
    except (TypeError, ValueError, zlib.error) as error:
        raise ValueError(f'sensed map {key} does not decode: {error}') from error
    size = np.dtype(dtype).itemsize
    if len(raw) % size or (count is not None and len(raw) != count * size):
        raise ValueError(f'sensed map {key} holds {len(raw)} bytes, expected '
                         f'{"a multiple of " + str(size) if count is None else count * size}')
    return np.frombuffer(raw, dtype=dtype).astype(float)
