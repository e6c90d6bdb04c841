"""
The map the scans have built: every cell of a world-sized grid is unknown, free or occupied.

Layout, written once: ``state[row, col]`` is a ``uint8`` array of :class:`CellState` values on
the geometry of a :class:`ehpf_ros.world.grid.Grid` (row grows with y, col with x; the grid's own
``free`` mask is not used). The states are ordered UNKNOWN < FREE < OCCUPIED and evidence only
ever raises a cell: a swept cell becomes FREE unless it is OCCUPIED, a cell holding a return
becomes OCCUPIED for good (the walls are static; occupied wins over free). So integrating scans,
and merging two maps, are both an element-wise maximum, and the order of scans does not matter.

The configuration space of the disk robot comes from the distance [m] of every cell centre to
the nearest occupied cell centre, or to the edge of the grid (the world's outer walls lie on
its border, so the edge counts as an obstacle surface even before it has been seen). A cell is
*blocked* when that distance is at most robot radius + margin. An occupied cell stands for a
return somewhere inside it, so distances carry up to half a cell diagonal of discretisation
error; choose the margin with that in mind.

Beside the cells the map keeps the returns themselves (:class:`Returns`, one per
:data:`RETURN_RESOLUTION_M` cell, to the millimetre): the planner's look at the known geometry
(:class:`ehpf_ros.planning.known_geometry.KnownGeometry`) reads walls finer than a cell. They
are derived from the same scans and are not written to the memory file, which keeps the cells.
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

from ehpf_ros.world.grid import DEFAULT_RESOLUTION, Grid
from ehpf_ros.world.model import World
from ehpf_ros.world.scan import clean_ranges, sweep

STATE_ENCODING = 'zlib+base64/uint8'  # how :meth:`SensedMap.to_dict` stores the state array
RETURN_RESOLUTION_M = 0.025  # [m] returns closer than this are kept once (:class:`Returns`)


class CellState(IntEnum):
    """What the scans know about a cell; larger values win when evidence is combined."""

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2


class Returns:
    """
    The returns of the scans, one per small cell, gathered scan by scan.

    Scans overlap, so most returns fall where earlier ones did: the first return in each
    ``resolution_m`` cell is kept, in the order seen, so that the record grows with the walls
    seen, and adding a scan costs what its new returns do, not what all those kept do.
    """

    def __init__(self, resolution_m: float = RETURN_RESOLUTION_M):
        self.resolution_m = resolution_m
        self._cells: set[int] = set()
        self._chunks: list[np.ndarray] = []
        self._points: np.ndarray | None = np.zeros((0, 2))

    def add(self, hits):
        """Keep the returns (K, 2) [m] that fall in a cell with none kept yet."""
        hits = np.asarray(hits, dtype=float).reshape(-1, 2)
        if not len(hits):
            return
        cells = np.floor(hits / self.resolution_m).astype(np.int64)
        keys = (cells[:, 0] << 32) + cells[:, 1]  # one integer per cell (|index| < 2**31)
        new = []
        for i, key in enumerate(keys.tolist()):
            if key not in self._cells:
                self._cells.add(key)
                new.append(i)
        if new:
            self._chunks.append(hits[new])
            self._points = None

    @property
    def points(self) -> np.ndarray:
        """Return the kept returns (H, 2) [m]."""
        if self._points is None:
            self._points = np.vstack(self._chunks)
        return self._points

    def __len__(self) -> int:
        """Return the number of returns kept."""
        return len(self._cells)


class SensedMap:
    """The accumulated scan evidence on a world-sized grid (see the module docstring)."""

    def __init__(self, grid: Grid, state: np.ndarray | None = None):
        self.grid = grid
        if state is None:
            state = np.full(grid.shape, CellState.UNKNOWN, dtype=np.uint8)
        state = np.asarray(state)
        if state.shape != grid.shape:
            raise ValueError(f'state of shape {state.shape} for a grid of {grid.shape}')
        if state.size and int(state.max()) > CellState.OCCUPIED:
            raise ValueError(f'state holds {int(state.max())}, not a CellState')
        self.state = state.astype(np.uint8, copy=True)
        self.returns = Returns()  # the returns of the scans added, not only their cells
        # Derived from the occupied cells; kept while ``state`` (public) shows the same ones.
        self._cached_occupied: np.ndarray | None = None
        self._distance_cache: np.ndarray | None = None
        self._tree_cache: cKDTree | None = None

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

    def add_scan(self, pose_xy, angles_world: np.ndarray, ranges: np.ndarray,
                 range_max: float) -> int:
        """
        Integrate one scan taken at ``pose_xy``; return how many cells changed state.

        ``angles_world`` [rad] already include the robot's yaw; ``ranges`` [m] follow REP 117
        (NaN invalid, ``+inf`` or ``>= range_max`` no return). The swept cells come from
        :func:`ehpf_ros.planning.local_problem.sweep`; every return marks its cell OCCUPIED.
        """
        ranges = clean_ranges(ranges, 0.0, range_max)
        swept = sweep(self.grid, pose_xy, angles_world, ranges, range_max)
        update = np.where(swept.free, np.uint8(CellState.FREE), np.uint8(CellState.UNKNOWN))
        cells = self.grid.cell_of(swept.hits)
        cells = cells[self.grid.contains(cells)]
        update[cells[:, 0], cells[:, 1]] = CellState.OCCUPIED
        self.returns.add(swept.hits)
        return self._raise_to(update)

    def merge(self, other: SensedMap) -> int:
        """Combine another map of the same geometry into this one; return the cells changed."""
        if not self.same_geometry(other):
            raise ValueError(f'cannot merge a map of {other.grid.shape} cells at '
                             f'{other.grid.resolution} m from {other.grid.origin} into one of '
                             f'{self.grid.shape} at {self.grid.resolution} m from '
                             f'{self.grid.origin}')
        self.returns.add(other.returns.points)
        return self._raise_to(other.state)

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
        """Return the (rows, cols) distance [m] of every cell centre to the nearest obstacle."""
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
        grid's edge, at the cost of the occupied cells (a disk of offsets stamped round each)
        rather than of a distance transform of the whole grid.
        """
        reach = max(0, int(math.ceil(distance_m / self.grid.resolution)))
        rows, cols = np.mgrid[-reach:reach + 1, -reach:reach + 1]
        # As the distance transform measures: the resolution times the root of a whole number.
        within = self.grid.resolution * np.sqrt((rows ** 2 + cols ** 2).astype(float)) \
            < distance_m
        offsets = np.stack([rows[within], cols[within]], axis=-1)
        cells = (np.argwhere(self.occupied)[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
        cells = cells[self.grid.contains(cells)]
        near = np.zeros(self.grid.shape, dtype=bool)
        near[cells[:, 0], cells[:, 1]] = True
        return near

    def distance_at(self, points: np.ndarray) -> np.ndarray:
        """Return the exact distance [m] of each (x, y) point to the nearest obstacle."""
        return self.distance_function()(points)

    def distance_function(self) -> Callable[[np.ndarray], np.ndarray]:
        """
        Return :meth:`distance_at` frozen on the current obstacles, for many calls in a row.

        The function measures from the occupied cell centres (a k-d tree) and from the grid's
        edge, and does not notice later changes to the map.
        """
        self._check_cache()
        if self._tree_cache is None and self._cached_occupied.any():
            self._tree_cache = cKDTree(self.grid.centre_of(np.argwhere(self._cached_occupied)))
        tree = self._tree_cache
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
        """Return the cells within ``robot_radius + margin`` [m] of an obstacle (or the edge)."""
        return self.obstacle_distance() <= robot_radius + margin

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
        copy = SensedMap(self.grid, self.state)
        copy.returns.add(self.returns.points)
        return copy

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict: geometry as numbers, the state zlib-compressed in base64."""
        packed = zlib.compress(np.ascontiguousarray(self.state, dtype=np.uint8).tobytes(), 6)
        return {'resolution': float(self.grid.resolution),
                'origin': [float(v) for v in self.grid.origin],
                'shape': [int(v) for v in self.grid.shape],
                'encoding': STATE_ENCODING,
                'state': base64.b64encode(packed).decode('ascii')}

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
        return cls(grid, state)
