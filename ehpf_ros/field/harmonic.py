"""
The harmonic boundary value problem on a grid: assemble and solve.

Its descent is :mod:`ehpf_ros.field.descent`'s.

The unknowns are the free cells that are neither source (V = 1) nor sink (V = 0). Each satisfies
the 5-point discrete Laplace equation ``sum over neighbours (V_n - V_c) = 0``:

* **Neumann** (the paper's eq. 2, the default): a neighbour that is an obstacle or lies beyond the
  grid border is simply dropped (no flux through that face), so the operator is the graph
  Laplacian of the free cells.
* **Dirichlet**: obstacle cells and the ghost cells beyond the border are held at V = 1, so every
  free cell keeps all four neighbours (the classical HPF of Connolly; compare the paper's Fig. 1).

After the Dirichlet cells are eliminated the matrix is symmetric positive definite (a graph
Laplacian plus a non-negative diagonal) and an M-matrix, which is why the direct solve below is
accurate even where V is tiny: the LDL^T factors of an M-matrix and a non-negative right-hand side
make forward and back substitution sums of non-negative terms, with no cancellation (checked in
test_field.py against the exact discrete solution down to V ~ 1e-32: relative error ~1e-14).

Solver choice, measured on the 2-core machines (bench/field_bench.py prints the table):

* SuperLU (``splu``) costs 12-25 ms on an 80x80 cluttered grid whatever the ordering (COLAMD,
  MMD_AT_PLUS_A in symmetric mode, geometric nested dissection with NATURAL); pyamg's smoothed
  aggregation with CG costs ~40 ms and gives only normwise accuracy; CHOLMOD through cholespy
  ~20 ms (analysis each call); a LAPACK band Cholesky ~20 ms.
* QDLDL (``qdldl`` wheel, a sparse LDL^T with AMD ordering) costs ~9 ms for a fresh factorisation,
  and ~3-4 ms when the symbolic analysis is reused. Reuse is made possible for every grid of one
  shape by factorising the *whole* rectangle with a fixed 5-point pattern: cells that are not
  unknowns become decoupled identity rows and missing couplings are stored zeros, so only the
  numbers change between scans. That is the path for local grids (up to ``REUSE_MAX_CELLS``):
  ~4.5 ms in all on 80x80, 250x faster than tuned red-black SOR. Local grids aligned with the
  world lattice come in at most four shapes (n or n + 1 cells a side), hence ``CACHE_SHAPES``.
  For big grids (the global planner) the fixed pattern wastes work on obstacle cells and a fresh
  factorisation of the reduced matrix is as cheap, so that is used there (two_walls at 0.05 m,
  38 000 cells: 80-120 ms). Cost grows ~x4.5 per 4x cells up to 80x80 and ~x4-8 beyond (the
  n^1.5 of a 2-D factorisation plus cache effects). AMD's weak spot is a large *open* regular
  grid (320x320 free: ~0.8 s against ~0.15 s cluttered), where SuperLU with geometric nested
  dissection would be ~2x faster; no planner grid is like that, so it is not special-cased.
* Without qdldl (e.g. a colcon workspace that has only Debian's python3-scipy) the module falls
  back to SuperLU in symmetric mode with MMD_AT_PLUS_A (the best SuperLU ordering measured);
  :func:`solver_notice` says so, for the caller to log where its log goes (a node's to /rosout:
  this module logs nothing itself, as it knows nothing of ROS).
"""

from __future__ import annotations

import enum
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy import ndimage

from ehpf_ros.world.grid import Grid

try:
    import qdldl
except ImportError:  # pragma: no cover - depends on the installation
    qdldl = None

REUSE_MAX_CELLS = 128 * 128  # grids up to this many cells reuse a per-shape symbolic factorisation
CACHE_SHAPES = 4  # how many grid shapes keep a factorisation object


class ObstacleCondition(enum.Enum):
    """Boundary condition on obstacle faces and the grid border."""

    NEUMANN = 'neumann'  # no flux: dV/dn = 0
    DIRICHLET = 'dirichlet'  # held at V = 1


@dataclass(frozen=True)
class HarmonicField:
    """
    A solved harmonic potential on a grid.

    ``potential`` is float (rows, cols): 1 on sources, 0 on sinks, harmonic in between; NaN on
    non-free cells and on free cells not connected to any sink, which ``unreachable`` (bool) marks.
    """

    grid: Grid  # geometry and free mask that was solved on
    potential: np.ndarray  # float (rows, cols)
    unreachable: np.ndarray  # bool (rows, cols): free cells not connected to any sink
    solve_ms: float  # wall time of solve_field [ms]
    sources: np.ndarray | None = None  # bool (rows, cols): free cells held at V = 1
    sinks: np.ndarray | None = None  # bool (rows, cols): free cells held at V = 0
    obstacles: ObstacleCondition = ObstacleCondition.NEUMANN
    # ln V without loss near V = 1 (there from the complementary solve 1 - V): what descend()
    # follows; -inf where V = 0, NaN where no value. None: descend follows ``potential``.
    log_potential: np.ndarray | None = None

    @property
    def valid(self) -> np.ndarray:
        """Return the bool (rows, cols) mask of cells that have a value (free and reachable)."""
        return np.isfinite(self.potential)

    def sink_mask(self) -> np.ndarray:
        """Return the sink cells (cells at exactly V = 0 if the sinks were not recorded)."""
        if self.sinks is not None:
            return self.sinks
        return self.potential == 0.0


# --------------------------------------------------------------------------------------------
# Assembly and solve


def solve_field(grid: Grid, sources: np.ndarray, sinks: np.ndarray,
                obstacles: ObstacleCondition = ObstacleCondition.NEUMANN,
                log_space: bool | None = None) -> HarmonicField:
    """
    Solve the discrete Laplace equation on the free cells of ``grid``.

    ``sources`` and ``sinks`` are bool masks of ``grid.shape`` (cells held at V = 1 and V = 0);
    only their free cells count. Raises ValueError when no free cell is a sink or a cell is both.

    ``log_space`` also solves for W = 1 - V (one more triangular solve, ~0.6 ms on 80x80) and
    gives the field ``log_potential``, which descend then follows: it orders cells where V rounds
    to 1, as it does far from the sink between Dirichlet walls. The default (None) does so for
    Dirichlet obstacles only: under Neumann conditions V ties near 1 only behind a source.
    """
    started = time.perf_counter()
    obstacles = ObstacleCondition(obstacles)
    free = np.asarray(grid.free, dtype=bool)
    sources = _mask(sources, free.shape, 'sources')
    sinks = _mask(sinks, free.shape, 'sinks')
    both = sources & sinks
    if both.any():
        raise ValueError(f'{int(both.sum())} cell(s) are both source and sink, e.g. (row, col) '
                         f'{tuple(int(i) for i in np.argwhere(both)[0])}')
    sources = sources & free
    sinks = sinks & free
    if not sinks.any():
        raise ValueError('no sink cell among the free cells: the field would be undetermined '
                         f'({int(free.sum())} free cells of {free.size})')

    reachable = _connected_to(free, sinks)
    unknown = reachable & ~sources & ~sinks
    if log_space is None:
        log_space = obstacles is ObstacleCondition.DIRICHLET
    diagonal, right, up, rhs = _equations(free, unknown, sources, sinks, obstacles)
    if not log_space:
        rhs = rhs[:1]
    solution = _solve(free.shape, unknown, diagonal, right, up, rhs)

    potential = np.full(free.shape, np.nan)
    potential[reachable] = np.clip(solution[0][reachable], 0.0, 1.0)
    potential[sources & reachable] = 1.0
    potential[sinks] = 0.0
    solve_ms = (time.perf_counter() - started) * 1e3
    return HarmonicField(grid, potential, free & ~reachable, solve_ms,
                         sources=sources, sinks=sinks, obstacles=obstacles,
                         log_potential=_log_potential(potential, solution[1]) if log_space
                         else None)


def _log_potential(potential: np.ndarray, complement: np.ndarray) -> np.ndarray:
    """
    Return ln V, taken from W = 1 - V (solved for itself) where V > 1/2.

    Where V is within rounding of 1 (far from the sinks under Dirichlet walls, or behind a
    source) V itself has ties, but W is small and exact, and ln V = log1p(-W) keeps its order.
    """
    with np.errstate(divide='ignore', invalid='ignore'):
        log_v = np.log(potential)  # NaN stays NaN, 0 gives -inf
    high = potential > 0.5
    log_v[high] = np.log1p(-np.clip(complement[high], 0.0, 1.0))
    return log_v


def _mask(mask: np.ndarray, shape: tuple[int, int], name: str) -> np.ndarray:
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != shape:
        raise ValueError(f'{name} mask of shape {mask.shape} for a grid of {shape}')
    return mask


def _connected_to(free: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Return the free cells 4-connected (through free cells) to a seed cell."""
    labels, count = ndimage.label(free)  # the default structure is 4-connectivity
    keep = np.zeros(count + 1, dtype=bool)
    keep[labels[seeds]] = True
    keep[0] = False  # label 0 is the non-free cells
    return keep[labels]


def _equations(free, unknown, sources, sinks, obstacles):
    """
    Return the full-grid equations: diagonal, couplings to the right/up neighbour, rhs.

    Rows of cells that are not unknowns are identity rows whose rhs is their held value (1 on
    sources, 0 elsewhere); couplings are -1 between two unknowns and 0 otherwise. ``rhs`` is
    (2, rows, cols): for V, and for its complement W = 1 - V (sinks at 1, the rest held at 0).
    """
    horizontal = free[:, :-1] & free[:, 1:]  # face between (r, c) and (r, c + 1) is open
    vertical = free[:-1, :] & free[1:, :]  # face between (r, c) and (r + 1, c) is open
    source = sources.astype(float)
    sink = sinks.astype(float)
    free_neighbours = np.zeros(free.shape)
    held_at_one = np.zeros(free.shape)  # neighbours held at V = 1 (sources)
    sink_neighbours = np.zeros(free.shape)  # neighbours held at W = 1 (sinks)
    for face, near, far in ((horizontal, np.s_[:, :-1], np.s_[:, 1:]),
                            (vertical, np.s_[:-1, :], np.s_[1:, :])):
        free_neighbours[near] += face
        free_neighbours[far] += face
        held_at_one[near] += face * source[far]
        held_at_one[far] += face * source[near]
        sink_neighbours[near] += face * sink[far]
        sink_neighbours[far] += face * sink[near]
    if obstacles is ObstacleCondition.DIRICHLET:
        # Obstacle neighbours and ghost cells beyond the border are held at V = 1 as well.
        held_at_one += 4.0 - free_neighbours
        free_neighbours = np.full(free.shape, 4.0)
    diagonal = np.where(unknown, free_neighbours, 1.0)
    rhs = np.stack([np.where(unknown, held_at_one, source),
                    np.where(unknown, sink_neighbours, sink)])
    right = -(horizontal & unknown[:, :-1] & unknown[:, 1:]).astype(float)
    up = -(vertical & unknown[:-1, :] & unknown[1:, :]).astype(float)
    return diagonal, right, up, rhs


class _FullGridPattern:
    """
    The upper-triangular CSC pattern of the 5-point operator on a whole rows x cols grid.

    Cells are numbered in geometric nested-dissection order (separators last): qdldl's AMD then
    finds an ordering with ~10% less fill and ~25% less factorisation time than from row-major
    numbering, on which AMD's tie-breaking is poor (measured on 80x80).
    """

    def __init__(self, shape: tuple[int, int]):
        rows, cols = shape
        self.size = rows * cols
        self.order = nested_dissection_order(rows, cols)  # matrix index -> row-major cell
        rank = np.empty(self.size, dtype=np.int64)
        rank[self.order] = np.arange(self.size)  # row-major cell -> matrix index
        index = rank.reshape(shape)
        first = np.concatenate([index.ravel(), index[:, :-1].ravel(), index[:-1, :].ravel()])
        second = np.concatenate([index.ravel(), index[:, 1:].ravel(), index[1:, :].ravel()])
        row_of_entry, col_of_entry = np.minimum(first, second), np.maximum(first, second)
        order = np.lexsort((row_of_entry, col_of_entry))  # CSC: by column, then row
        self.indices = row_of_entry[order]
        self.indptr = np.searchsorted(col_of_entry[order], np.arange(self.size + 1))
        self.slot = np.empty(len(order), dtype=np.int64)
        self.slot[order] = np.arange(len(order))  # entry k (diagonal, right, up) -> CSC slot
        self.lock = threading.Lock()
        self.solver = None  # qdldl.Solver, factorised once, then only updated

    def matrix(self, diagonal, right, up) -> sp.csc_matrix:
        """Return the upper-triangular matrix with these values in the fixed pattern."""
        data = np.empty(len(self.slot))
        data[self.slot] = np.concatenate([diagonal.ravel(), right.ravel(), up.ravel()])
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))

    def solve(self, diagonal, right, up, rhs) -> np.ndarray:
        """Factorise (reusing the symbolic analysis), solve each rhs; return their values."""
        upper = self.matrix(diagonal, right, up)
        flat = rhs.reshape(len(rhs), -1)
        values = np.empty_like(flat)
        with self.lock:
            if self.solver is None:
                self.solver = qdldl.Solver(upper, upper=True)
            else:
                self.solver.update(upper, upper=True)
            for k, b in enumerate(flat):
                values[k, self.order] = self.solver.solve(b[self.order])
        return values.reshape(rhs.shape)


def nested_dissection_order(rows: int, cols: int, leaf: int = 4) -> np.ndarray:
    """Return the row-major cell indices of a rows x cols grid in nested-dissection order."""
    index = np.arange(rows * cols).reshape(rows, cols)
    parts = []

    def dissect(r0, r1, c0, c1):
        if r1 <= r0 or c1 <= c0:
            return
        if (r1 - r0) * (c1 - c0) <= leaf * leaf or min(r1 - r0, c1 - c0) <= 2:
            parts.append(index[r0:r1, c0:c1].ravel())
        elif c1 - c0 >= r1 - r0:
            middle = (c0 + c1) // 2
            dissect(r0, r1, c0, middle)
            dissect(r0, r1, middle + 1, c1)
            parts.append(index[r0:r1, middle])
        else:
            middle = (r0 + r1) // 2
            dissect(r0, middle, c0, c1)
            dissect(middle + 1, r1, c0, c1)
            parts.append(index[middle, c0:c1])

    dissect(0, rows, 0, cols)
    return np.concatenate(parts)


_PATTERNS: OrderedDict[tuple[int, int], _FullGridPattern] = OrderedDict()
_PATTERNS_LOCK = threading.Lock()


def solver_notice() -> str | None:
    """Return what a user should be told about the sparse solver in use; None when all is well."""
    if qdldl is None:
        return ('qdldl is not installed: harmonic fields are solved with SuperLU, about 3x '
                'slower (pip install qdldl for the fast path)')
    return None


def _pattern(shape: tuple[int, int]) -> _FullGridPattern:
    with _PATTERNS_LOCK:
        pattern = _PATTERNS.pop(shape, None) or _FullGridPattern(shape)
        _PATTERNS[shape] = pattern
        while len(_PATTERNS) > CACHE_SHAPES:
            _PATTERNS.popitem(last=False)
        return pattern


def _solve(shape, unknown, diagonal, right, up, rhs) -> np.ndarray:
    """Solve the full-grid equations for each rhs (k, rows, cols); return (k, rows, cols)."""
    if not unknown.any():
        return rhs.copy()
    if qdldl is None:
        return _solve_superlu(shape, unknown, diagonal, right, up, rhs)
    if unknown.size <= REUSE_MAX_CELLS:
        return _pattern(shape).solve(diagonal, right, up, rhs)
    upper, b, where = _reduced(shape, unknown, diagonal, right, up, rhs)
    solver = qdldl.Solver(upper, upper=True)
    values = rhs.copy()
    for k in range(len(rhs)):
        values[k][where] = solver.solve(b[:, k])
    return values


def _reduced(shape, unknown, diagonal, right, up, rhs):
    """Return the upper-triangular CSC matrix and rhs restricted to the unknowns."""
    number = np.full(shape, -1, dtype=np.int64)
    number[unknown] = np.arange(int(unknown.sum()))
    n = int(unknown.sum())
    rows, cols, data = [number[unknown]], [number[unknown]], [diagonal[unknown]]
    for coupling, near, far in ((right, np.s_[:, :-1], np.s_[:, 1:]),
                                (up, np.s_[:-1, :], np.s_[1:, :])):
        linked = coupling != 0.0
        rows.append(number[near][linked])
        cols.append(number[far][linked])
        data.append(coupling[linked])
    upper = sp.csc_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n))
    return upper, rhs[:, unknown].T.copy(), unknown


def _solve_superlu(shape, unknown, diagonal, right, up, rhs) -> np.ndarray:
    upper, b, where = _reduced(shape, unknown, diagonal, right, up, rhs)
    full = (upper + sp.triu(upper, k=1).T).tocsc()
    lu = spla.splu(full, permc_spec='MMD_AT_PLUS_A', diag_pivot_thresh=0.0,
                   options={'SymmetricMode': True})
    values = rhs.copy()
    solution = lu.solve(b)
    for k in range(len(rhs)):
        values[k][where] = solution[:, k]
    return values
