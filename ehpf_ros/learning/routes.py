"""
Routes on the sensed map: their price, their clearance check, and the geometry that shortens them.

A route is an (M, 2) array of via points [m] from start to goal, both included, in the world
frame. :class:`RouteCostModel` prices one on a :class:`ehpf_ros.learning.sensed_map.SensedMap`
(length, the preferred clearance, unknown space in EXPLORE mode, the safety term of the paper's
eq. 6) and says where it is infeasible; :func:`route_is_safe` is the one clearance check every
published or accepted route passes; :func:`shortcut`, :func:`smooth_corners` and
:func:`grid_route` (Dijkstra on the 8-connected cost grid, string-pulled) shorten and seed the
routes that :mod:`ehpf_ros.learning.evolution` evolves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from functools import cached_property
from typing import Protocol, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ehpf_ros.learning.clearance import CHECK_MARGIN_M, HARD_MARGIN_M, ROUTE_MARGIN_M
from ehpf_ros.learning.sensed_map import ROUNDING_M, SensedMap, within_limit
from ehpf_ros.world.grid import EIGHT_CONNECTED, grid_moves

INFEASIBLE_COST = 1.0e3  # added to the cost of a route that crosses a forbidden cell
INFEASIBLE_COST_PER_M = 1.0e2  # [1/m] and this per metre of it, so the GA can climb out
MIN_CLEARANCE_M = CHECK_MARGIN_M  # [m] robot edge to sensed obstacle every route keeps
ENDPOINT_ESCAPE_M = 0.15  # [m] around start and goal only contact is forbidden (to leave a wall)
CUMULATIVE_SLACK = 1e-9  # relative slack when a shortcut is compared with the path it replaces


class Mode(Enum):
    """How a route may use space the scans have not seen."""

    CONSERVATIVE = 'conservative'
    EXPLORE = 'explore'

    @classmethod
    def parse(cls, text: str | Mode) -> Mode:
        """Return the mode named by ``text`` (case-insensitive), or raise ValueError."""
        if isinstance(text, Mode):
            return text
        try:
            return cls(str(text).strip().lower())
        except ValueError:
            raise ValueError(f"mode '{text}': expected one of "
                             f'{[m.value for m in cls]}') from None


@dataclass(frozen=True)
class EvolutionSettings:
    """
    Settings of the route evolution; the GA defaults follow the paper.

    The paper ran MATLAB's GA toolbox on binary genes with a mutation rate of 0.001 per bit.
    Here a gene is a real via point coordinate, so each gene is mutated with the probability
    that one of its ``gene_bits`` bits would flip, ``1 - (1 - 0.001) ** 16`` (about 1.6 %), by
    a Gaussian step of ``mutation_sigma_m``; every offspring goes through mutation, as in the
    toolbox. The number of via points changes by insertion and deletion mutations.
    """

    population: int = 50
    generations: int = 40
    crossover_probability: float = 0.7
    mutation_rate_per_bit: float = 0.001  # the paper's
    gene_bits: int = 16  # bits per gene that rate applied to
    mutation_sigma_m: float = 0.05  # [m] Gaussian step of a mutated coordinate
    insert_probability: float = 0.1  # per offspring: add a via point on a random edge
    delete_probability: float = 0.1  # per offspring: drop a random via point
    tournament_size: int = 3
    elite: int = 2  # best individuals copied unchanged into the next generation
    max_via_points: int = 40  # interior via points an individual may hold
    margin_m: float = ROUTE_MARGIN_M  # [m] preferred clearance beyond the robot radius (soft)
    hard_margin_m: float = HARD_MARGIN_M  # [m] clearance beyond the radius no route goes below
    # [m] every route returned passes route_is_safe at it; where the only way the robot drove
    # is narrower than the hard margin, a route keeps what it drove, and never less than this.
    check_margin_m: float = CHECK_MARGIN_M
    near_cost_per_m: float = 1.0  # extra cost per metre closer than radius + margin_m
    safety_weight_m2: float = 0.01  # [m^2] weight of eq. 6's 1 / |r - r_obst| per via point
    unknown_cost_per_m: float = 0.5  # EXPLORE: extra cost per metre of unknown space crossed
    loop_tolerance_m: float = 0.15  # [m] a return this close to an earlier point closes a loop
    resample_step_m: float = 0.10  # [m] spacing the driven paths are resampled to
    smoothing_cut_m: float = 0.30  # [m] how far from a corner the corner cutting may start
    smoothing_passes: int = 3
    attempts_used: int = 3  # most recent attempts seeded from
    # [m] a new route replaces the route the last attempt followed only when it is this much
    # shorter (CONSERVATIVE) or cheaper (EXPLORE): an unchanged route is driven again exactly
    # (lockstep runs are deterministic), so attempts never get longer by tracking noise alone.
    min_improvement_m: float = 0.05

    @property
    def gene_mutation_probability(self) -> float:
        """Return the probability that one coordinate is mutated (the per-bit rate lifted)."""
        return 1.0 - (1.0 - self.mutation_rate_per_bit) ** self.gene_bits


# --- polyline helpers --------------------------------------------------------------------------

def remove_repeats(points: np.ndarray, tolerance_m: float = 1e-9) -> np.ndarray:
    """Return the polyline without consecutive points closer than ``tolerance_m``."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    keep = [0]
    for i in range(1, len(p)):
        if np.linalg.norm(p[i] - p[keep[-1]]) > tolerance_m:
            keep.append(i)
    if keep[-1] != len(p) - 1:
        keep[-1] = len(p) - 1  # the end point is kept exactly
    return p[keep]


def remove_loops(points: np.ndarray, tolerance_m: float) -> np.ndarray:
    """
    Return the polyline with its repeated and back-and-forth moves cut out.

    Walking from the start, whenever the path later comes back within ``tolerance_m`` of the
    current point, everything in between (a loop, or a move out and back) is dropped and the
    walk continues from the last such return. First and last point are kept.
    """
    p = remove_repeats(points)
    if len(p) < 3:
        return p
    kept = [0]
    i = 0
    while i < len(p) - 1:
        near = np.flatnonzero(np.linalg.norm(p[i + 1:] - p[i], axis=1) <= tolerance_m)
        if len(near) and near[-1] > 0:
            i = i + 1 + int(near[-1])  # jump to the last return near p[i]
            if i == len(p) - 1:
                kept[-1] = i  # the end point replaces the point it returned to
                break
            kept[-1] = i
            continue
        i += 1
        kept.append(i)
    if kept[0] != 0:
        kept.insert(0, 0)
    return p[kept]


def resample(points: np.ndarray, step_m: float) -> np.ndarray:
    """Return the polyline resampled at arc-length spacing of at most ``step_m``, ends kept."""
    p = remove_repeats(points)
    if len(p) < 2:
        return p
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    count = max(2, int(math.ceil(arc[-1] / step_m)) + 1)
    s = np.linspace(0.0, arc[-1], count)
    return np.column_stack([np.interp(s, arc, p[:, 0]), np.interp(s, arc, p[:, 1])])


def _sample_segments(starts: np.ndarray, ends: np.ndarray, step: float):
    """
    Return sample points along segments: (points (S, 2), weight [m] (S,), segment index (S,)).

    Each segment is cut into the fewest equal pieces of at most ``step`` and sampled at the
    piece mid-points and its two ends (ends weigh 0, so weights sum to the segment length).
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    ends = np.asarray(ends, dtype=float).reshape(-1, 2)
    edge = ends - starts
    length = np.linalg.norm(edge, axis=1)
    pieces = np.maximum(1, np.ceil(length / step).astype(int))
    index = np.repeat(np.arange(len(starts)), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    t = (np.arange(len(index)) - first + 0.5) / pieces[index]
    middle = starts[index] + t[:, None] * edge[index]
    weight = (length / pieces)[index]
    all_points = np.vstack([middle, starts, ends])
    all_weight = np.concatenate([weight, np.zeros(2 * len(starts))])
    segment = np.concatenate([index, np.arange(len(starts)), np.arange(len(starts))])
    return all_points, all_weight, segment


# --- the cost of a route on the sensed map ------------------------------------------------------

class RouteCostModel:
    """
    Scores routes on one sensed map: forbidden cells, priced cells, obstacle distances.

    A sample point is *forbidden* outside the grid, in a cell within robot radius +
    ``hard_margin_m`` of a sensed obstacle, and in CONSERVATIVE mode in an unknown cell; a route
    with a forbidden sample is infeasible. Each metre costs 1, plus ``near_cost_per_m`` within
    robot radius + ``margin_m`` (the preferred clearance, so that only a gap too narrow for it
    is passed closer), plus, in EXPLORE mode, ``unknown_cost_per_m`` over unknown cells.
    Within ``ENDPOINT_ESCAPE_M`` of an endpoint only actual contact is forbidden, so that a
    robot standing too close to a wall may leave; the endpoint cells are never unknown-forbidden
    (the robot stands there, or will). Samples lie at most ``resolution / 2`` apart.
    """

    def __init__(self, sensed_map: SensedMap, robot_radius_m: float, hard_margin_m: float,
                 mode: Mode, settings: EvolutionSettings,
                 endpoints: Sequence[np.ndarray] = (), margin_m: float | None = None):
        self.map = sensed_map
        self.mode = mode
        self.settings = settings
        self.hard_margin_m = hard_margin_m
        self.grid = sensed_map.grid
        self.step = sensed_map.grid.resolution / 2.0
        unknown = sensed_map.unknown
        self._radius_m = robot_radius_m
        # The distance a sample must keep from the nearest obstacle [m], by the sample's cell.
        self._limit = np.full(self.grid.shape, robot_radius_m + hard_margin_m)
        self._escape = np.zeros(self.grid.shape, dtype=bool)  # cells near an endpoint
        if endpoints:
            centres = self.grid.centres()
            for point in endpoints:
                point = np.asarray(point, dtype=float).reshape(2)
                self._escape |= np.linalg.norm(centres - point, axis=-1) <= ENDPOINT_ESCAPE_M
            self._limit[self._escape] = robot_radius_m
        self._unknown_forbidden = np.zeros_like(unknown)
        if mode is Mode.CONSERVATIVE:
            allowed_unknown = np.zeros_like(unknown)
            for point in endpoints:
                cell = self.grid.cell_of(np.asarray(point, dtype=float).reshape(2))
                if self.grid.contains(cell):
                    allowed_unknown[cell[0], cell[1]] = True
            self._unknown_forbidden = unknown & ~allowed_unknown
        near = sensed_map.blocked(robot_radius_m, hard_margin_m if margin_m is None
                                  else max(margin_m, hard_margin_m))
        self.unknown_price = settings.unknown_cost_per_m if mode is Mode.EXPLORE else 0.0
        self.unknown = unknown
        self.price = 1.0 + self.unknown_price * unknown + settings.near_cost_per_m * near
        self._distance = sensed_map.distance_function()
        self._centre_distance = sensed_map.obstacle_distance()
        # A cell's diagonal [m], widened by far more than the rounding of the distances.
        self._diagonal = self.grid.resolution * math.sqrt(2.0) + ROUNDING_M

    @cached_property
    def forbidden(self) -> np.ndarray:
        """
        Return the bool (rows, cols) cells a cell path may not cross (:func:`grid_route`).

        Blocked within the hard margin, near an endpoint only on contact, unknown ones too in
        CONSERVATIVE mode. Built on first use: the samples of segments are judged by
        :meth:`_lookup` without it, and measuring the cells about the limit costs what the rest
        of the model does.
        """
        forbidden = self.map.blocked(self._radius_m, self.hard_margin_m)
        if self._escape.any():
            forbidden = np.where(self._escape, self.map.blocked(self._radius_m, 0.0), forbidden)
        return forbidden | self._unknown_forbidden

    def _lookup(self, points: np.ndarray):
        """
        Return (forbidden, unknown, price) per sample point; outside is forbidden.

        Nearness to obstacles is measured from the sample itself to the returns
        (:meth:`~ehpf_ros.learning.sensed_map.SensedMap.distance_at`), not from its cell's
        centre nor to the occupied cells' centres: a route keeps the hard margin from what the
        scans showed, as the local fields of the first attempt do.
        """
        cells = self.grid.cell_of(points)
        inside = self.grid.contains(cells)
        rows = np.where(inside, cells[:, 0], 0)
        cols = np.where(inside, cells[:, 1], 0)
        # The centre's distance to the occupied cells' centres differs from the sample's to the
        # returns by at most the way to the cell's centre and the way from a return to its
        # cell's centre (half a diagonal each): only samples that bound leaves undecided are
        # measured.
        close = within_limit(self._centre_distance[rows, cols], self._limit[rows, cols],
                             self._diagonal, lambda unsure: self._distance(points[unsure]))
        return (close | self._unknown_forbidden[rows, cols] | ~inside,
                self.unknown[rows, cols] & inside, self.price[rows, cols])

    def segment_figures(self, starts: np.ndarray, ends: np.ndarray):
        """Return per segment: length [m], unknown [m], priced cost, forbidden [m] (or so)."""
        points, weight, segment = _sample_segments(starts, ends, self.step)
        forbidden, unknown, price = self._lookup(points)
        count = len(np.asarray(starts).reshape(-1, 2))
        length = np.bincount(segment, weights=weight, minlength=count)
        unknown_m = np.bincount(segment, weights=weight * unknown, minlength=count)
        priced = np.bincount(segment, weights=weight * price, minlength=count)
        # End samples weigh nothing, but a forbidden one must still count.
        forbidden_m = np.bincount(segment, weights=np.maximum(weight, self.step) * forbidden,
                                  minlength=count)
        return length, unknown_m, priced, forbidden_m

    def segment_cost(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (priced cost, feasible) per segment."""
        _, _, priced, forbidden_m = self.segment_figures(starts, ends)
        return priced, forbidden_m == 0.0

    def safety(self, via: np.ndarray) -> float:
        """Return eq. 6's safety term summed over the interior via points."""
        if len(via) == 0:
            return 0.0
        distance = np.maximum(self._distance(via), self.grid.resolution / 2.0)
        return float(self.settings.safety_weight_m2 * np.sum(1.0 / distance))

    def figures(self, route: np.ndarray) -> dict[str, float]:
        """Return length_m, unknown_m, forbidden_m and cost (penalties included) of a route."""
        route = np.asarray(route, dtype=float).reshape(-1, 2)
        length, unknown_m, priced, forbidden_m = (
            float(v.sum()) for v in self.segment_figures(route[:-1], route[1:]))
        cost = priced + self.safety(route[1:-1])
        if forbidden_m > 0.0:
            cost += INFEASIBLE_COST + INFEASIBLE_COST_PER_M * forbidden_m
        return {'length_m': length, 'unknown_m': unknown_m, 'forbidden_m': forbidden_m,
                'cost': cost}


# --- deterministic route improvement ------------------------------------------------------------

class SegmentPricing(Protocol):
    """What :func:`smooth_corners` asks of a map: the cost and feasibility of segments."""

    def segment_cost(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (cost, feasible) of each straight segment from ``starts`` (K, 2) to ``ends``."""


def shortcut(points: np.ndarray, model: RouteCostModel) -> np.ndarray:
    """
    Return the polyline with straight moves wherever the map allows (string pulling).

    From each kept point, jump to the farthest later point whose straight segment is feasible
    and costs no more than the stretch of polyline it replaces. Edges of the input that are
    infeasible themselves are kept (and show up as infeasible in the route's figures).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        return p.copy()
    edge_cost, _ = model.segment_cost(p[:-1], p[1:])
    cumulative = np.concatenate([[0.0], np.cumsum(edge_cost)])
    kept = [0]
    i = 0
    while i < len(p) - 1:
        later = np.arange(i + 1, len(p))
        cost, feasible = model.segment_cost(np.repeat(p[i:i + 1], len(later), axis=0), p[later])
        along = cumulative[later] - cumulative[i]
        good = feasible & (cost <= along * (1.0 + CUMULATIVE_SLACK) + 1e-12)
        good[0] = True  # the polyline's own edge, feasible or not
        i = int(later[np.flatnonzero(good)[-1]])
        kept.append(i)
    return p[kept]


def smooth_corners(points: np.ndarray, model: SegmentPricing, cut_m: float,
                   passes: int) -> np.ndarray:
    """
    Return the polyline with its corners cut where the map allows (Chaikin-style smoothing).

    A corner b between a and c is replaced by the two points at ``min(cut_m, 0.45 |edge|)`` from
    b along each edge when the cut segment is feasible and the route gets cheaper; by the
    triangle inequality such a cut only shortens the route. ``model`` prices segments: a
    :class:`RouteCostModel`, or a scan's local problem
    (:meth:`ehpf_ros.planning.local_problem.LocalProblem.segment_cost`).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    for _ in range(passes):
        if len(p) < 3:
            break
        changed = False
        out = [p[0]]
        for k in range(1, len(p) - 1):
            a, b, c = out[-1], p[k], p[k + 1]
            d_ab, d_bc = np.linalg.norm(b - a), np.linalg.norm(c - b)
            if d_ab < 1e-9 or d_bc < 1e-9:
                out.append(b)
                continue
            q = b + (a - b) * min(cut_m, 0.45 * d_ab) / d_ab
            r = b + (c - b) * min(cut_m, 0.45 * d_bc) / d_bc
            # The two pieces the cut replaces and the cut, priced in one call.
            cost, feasible = model.segment_cost(np.array([q, b, q]), np.array([b, r, r]))
            if feasible[2] and cost[2] < cost[0] + cost[1] - 1e-12:
                out.extend([q, r])
                changed = True
            else:
                out.append(b)
        out.append(p[-1])
        p = np.array(out)
        if not changed:
            break
    return p


def grid_route(model: RouteCostModel, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """
    Return the cheapest 8-connected cell path from start to goal on the cost grid, or None.

    Each move costs its length times the mean price of its two cells (the model's per-metre
    price: free 1, near an obstacle or unknown more), forbidden cells are impassable; diagonal
    moves need both side cells passable. The path runs through cell centres, with the exact
    start and goal at its ends.
    """
    grid = model.grid
    rows, cols = grid.shape
    passable = ~model.forbidden
    start_cell = grid.cell_of(np.asarray(start, dtype=float))
    goal_cell = grid.cell_of(np.asarray(goal, dtype=float))
    if not (grid.contains(start_cell) and grid.contains(goal_cell)):
        return None
    if not (passable[tuple(start_cell)] and passable[tuple(goal_cell)]):
        return None
    # Moves one way each: the graph is undirected.
    moves = grid_moves(rows, cols, EIGHT_CONNECTED)
    heads, tails = moves.heads[moves.forward], moves.tails[moves.forward]
    crossed = moves.crossed[moves.forward]
    open_cell = passable.ravel()
    # No corner cutting: the two cells beside a diagonal move must be passable too.
    ok = open_cell[heads] & open_cell[tails] & open_cell[crossed[:, 0]] & open_cell[crossed[:, 1]]
    heads, tails = heads[ok], tails[ok]
    price = model.price.ravel()
    lengths = moves.lengths[moves.forward][ok]
    weights = 0.5 * lengths * grid.resolution * (price[heads] + price[tails])
    graph = csr_matrix((weights, (heads, tails)), shape=(rows * cols, rows * cols))
    index = np.arange(rows * cols).reshape(rows, cols)
    source, target = index[tuple(start_cell)], index[tuple(goal_cell)]
    distance, predecessor = dijkstra(graph, directed=False, indices=source,
                                     return_predecessors=True, min_only=False)
    if not np.isfinite(distance[target]):
        return None
    order = [target]
    while order[-1] != source:
        order.append(int(predecessor[order[-1]]))
    cells = np.column_stack(np.unravel_index(np.array(order[::-1]), (rows, cols)))
    path = grid.centre_of(cells)
    path[0], path[-1] = start, goal
    return path


# --- the safety check -------------------------------------------------------------------------

def route_is_safe(route: np.ndarray, sensed_map: SensedMap, robot_radius: float,
                  mode: Mode | str, clearance_m: float = MIN_CLEARANCE_M) -> bool:
    """
    Return whether a route keeps the robot clear of every sensed obstacle.

    Every sample along the route (at most half a cell apart) must lie farther than
    ``robot_radius + clearance_m`` from every sensed return (:meth:`SensedMap.distance_at`) and
    from the grid's edge, and in
    CONSERVATIVE mode in a sensed free cell (the cells of the first and last point excepted
    when unknown: the robot stands there). Also false for fewer than two points or non-finite
    ones.
    """
    route = np.asarray(route, dtype=float)
    if route.ndim != 2 or route.shape[1] != 2 or len(route) < 2:
        return False
    if not np.all(np.isfinite(route)):
        return False
    model = RouteCostModel(sensed_map, robot_radius, clearance_m, Mode.parse(mode),
                           EvolutionSettings(near_cost_per_m=0.0),
                           endpoints=(route[0], route[-1]))
    return bool(model.figures(route)['forbidden_m'] == 0.0)


def least_clearance(path: np.ndarray, sensed_map: SensedMap, robot_radius_m: float) -> float:
    """
    Return the least clearance [m] beyond the radius along a path, to the sensed obstacles.

    Measured as the cost model does (:meth:`SensedMap.distance_at`, every half cell), but not
    within ``ENDPOINT_ESCAPE_M`` of either end, where only contact is forbidden; inf where
    nothing is left.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) < 2:
        return math.inf
    points = resample(path, sensed_map.grid.resolution / 2.0)
    ends = path[[0, -1]]
    away = np.linalg.norm(points[:, None] - ends[None], axis=-1).min(axis=1) > ENDPOINT_ESCAPE_M
    if not away.any():
        return math.inf
    return float(sensed_map.distance_at(points[away]).min()) - robot_radius_m


# --- the genetic algorithm --------------------------------------------------------------------
