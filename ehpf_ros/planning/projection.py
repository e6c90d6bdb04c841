"""
The projected point q_p: the goal, the line of sight, or the genetic searches of eqs. 5 and 6.

The order follows the paper's section 2.2: if the goal is inside the sensed region and
reachable, the segment ends at the goal; else if the line of sight towards the goal reaches the
frontier through free space, q_p is where it meets the frontier (at the usable radius, a little
inside the rim so that the disk fits); else a GA runs in each quadrant around the robot over the
frontier positions there (fitness eq. 5), the best quadrant's via point picks an arc, and a
second GA moves q_p along that arc (fitness eq. 6) away from the obstacles that bound it.

The GAs follow the paper's Matlab toolbox set-up: 50 individuals, crossover 0.7, mutation
0.001 per bit, bit-string individuals, the population started on the free points of the
frontier. What they search is continuous: a 16-bit gene is a position along the frontier (the
free arcs of a quadrant for eq. 5, the chosen arc for eq. 6), anywhere between the beams, not
only at them (:class:`FrontierLine`). The beams' own positions, which a scan can enumerate,
are the exhaustive baseline (``GAConfig.exhaustive``). Fitness at a position between two beams
takes the way on to the goal interpolated between theirs (it changes by at most the distance
moved) and the distance from the robot, the visited penalty and eq. 6's safety term exactly.
DEAP's selection, crossover and mutation breed them, over the population as one array
(:mod:`ehpf_ros.learning.genetic`): each GA draws from a generator of its own seeded from
:attr:`GAConfig.seed`, never from a stream that other threads share.

Points already visited count against a candidate (:func:`visited_penalty`), added to both
fitness functions, so that the robot does not oscillate between two frontiers.

Given the returns of the earlier scans, the choice also looks at the known geometry
(:class:`ehpf_ros.planning.known_geometry.KnownGeometry`): the second term of eqs. 5 and 6 becomes
the length of the way round what is known (unknown space counted free, walls seen running out of
the range continued,
:func:`wall_continuations`), the line of sight is taken only where its way on is clear of it,
and where every frontier arc turns away from a way on that the scan cannot yet show (a narrow
passage beside a wall's end), q_p gets closer to it instead (:func:`approach_point`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ehpf_ros.learning.genetic import cross_one_point_rows, flip_bits_rows, select_tournament_rows
from ehpf_ros.planning.known_geometry import (KnownGeometry, KnownGeometryCache, SEALED_COST_M,
                                              wall_continuations)
from ehpf_ros.planning.local_problem import LocalProblem

QUADRANT_RAD = math.pi / 2.0
TOURNAMENT_SIZE = 2  # binary tournaments
# A detour the frontier arcs force that is worth getting closer for, as a fraction of the
# usable radius (one step): a failed approach costs about a step there and back.
APPROACH_GAIN = 0.5
APPROACH_MIN_STEP = 0.25  # of the usable radius: the shortest step that gets closer
# [m] but a step this long always counts: with a long range the usable radius is metres, and a
# 12 m sensor standing 1 m above the gap out of a corridor had to step 2.9 m away from it
# (and back) on every approach. Above 0.25 of the usable radius of any sensor up to 5 m.
APPROACH_STEP_M = 1.2
APPROACH_TIE_M = 0.05  # [m] approach points this close to the best count as equal: go farthest

GENE_BITS = 16  # bits of a position gene: 65 536 positions along a frontier of a few metres
PIECE_GAP_CELLS = 2.5  # arc positions farther apart than this many cells have a gap between
UNREACHABLE_COST_M = 1e6  # [m] the fitness added where a position between beams is not free
# Visited points closer than this fraction of the visited penalty's radius are one place visited
# again (visited_penalty). Summed cones instead priced a way driven once by how densely it was
# planned on: 2-3 weights on the way back out of a dead end, so the robot looped round the
# other side of the room. Over backslide_suite(60, s) for s = 0, 2, 3, attempt 1 offline:
# mean 1.235 / 1.190 / 1.236 -> 1.225 / 1.184 / 1.232, worst 2.65 / 2.05 / 2.07 -> 2.46 / 1.94 /
# 1.88. A plain max (no count) left posts_r26_fov180_37 cycling in place to the time limit.
SAME_PLACE = 0.25


class ProjectionMethod(Enum):
    """How q_p was chosen."""

    GOAL = 'goal'
    LINE_OF_SIGHT = 'line_of_sight'
    GA = 'ga'
    APPROACH = 'approach'  # inside the sensed region, closer to a way on the arcs do not show


@dataclass(frozen=True)
class GAConfig:
    """
    Parameters of the two genetic searches and of the fitness terms.

    ``mutation`` is the per-bit flip probability of a :data:`GENE_BITS`-bit position gene. A GA
    stops after ``generations``, or earlier once the best fitness has not improved for
    ``stall_generations`` (as Matlab's StallGenLimit). The population starts on the frontier
    positions themselves, as the paper does ("uses as the population all free points of the
    boundary"): on ``population`` of them spread evenly (all of them when there are fewer, and
    random genes for the rest); the generations then search between them.
    ``obstacle_weight`` [m^2] scales the paper's 1/|r - r_obst| term of eq. 6 (1 in the paper);
    ``visited_weight`` [m] and ``visited_radius_m`` shape :func:`visited_penalty`; the radius
    defaults to the problem's usable radius (one step), so the whole way back is penalised.
    With the look at the known geometry (:class:`KnownGeometry`) the remembered walls already
    keep the robot from turning back for nothing, and the way on may well lead back past where
    it has been (out of a dead end): ``visited_weight_known`` replaces ``visited_weight`` then,
    small enough not to block that way and enough to break cycles among near-equal choices.
    ``exhaustive`` takes the least fitness among the beams' own frontier positions instead of
    running the GAs (the baseline of ``bench/planner_bench.py``).
    """

    population: int = 50
    crossover: float = 0.7
    mutation: float = 0.001
    generations: int = 20
    seed: int = 0
    stall_generations: int = 2
    obstacle_weight: float = 0.1  # [m^2]
    visited_weight: float = 3.0  # [m]
    visited_weight_known: float = 1.0  # [m], instead, when the known geometry is looked at
    visited_radius_m: float | None = None  # [m]; None: the usable radius of the problem
    exhaustive: bool = False


@dataclass(frozen=True)
class ProjectedPoint:
    """The chosen end of the next segment, how it was found, its arc and its fitness."""

    xy: tuple[float, float]  # [m]
    method: ProjectionMethod
    arc_index: int | None  # index into LocalProblem.arcs; None for the goal
    fitness: float  # the fitness of the final choice (eq. 6, eq. 5 or the plain distance) [m]


def fitness_eq5(q_s, r, q_g) -> np.ndarray:
    """Return eq. 5, |q_s - r| + |r - q_g| [m], for each via point r of shape (..., 2)."""
    r = np.asarray(r, dtype=float)
    return (np.linalg.norm(r - np.asarray(q_s, float), axis=-1)
            + np.linalg.norm(np.asarray(q_g, float) - r, axis=-1))


def obstacle_repulsion(r, r_obst, obstacle_weight: float = 1.0) -> np.ndarray:
    """Return eq. 6's safety term, the sum over k of w / |r - r_obst_k|, for each r (..., 2)."""
    r = np.asarray(r, dtype=float)
    ends = np.asarray(r_obst, dtype=float).reshape(-1, 2)
    repulsion = np.zeros(r.shape[:-1])
    for end in ends:
        repulsion = repulsion + obstacle_weight / np.maximum(
            np.linalg.norm(r - end, axis=-1), np.finfo(float).eps)
    return repulsion


def place_visits(visited_xy, radius_m: float) -> np.ndarray:
    """Return how often (V,) the place of each visited point was visited (:data:`SAME_PLACE`)."""
    visited = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
    apart = np.linalg.norm(visited[:, None, :] - visited[None, :, :], axis=-1)
    return (apart <= SAME_PLACE * radius_m).sum(axis=1)


def visited_penalty(r, visited_xy, weight_m: float, radius_m: float,
                    visits=None) -> np.ndarray:
    """
    Return the penalty [m] of candidates r near points already visited.

    A visited point with n visited points (itself included) within :data:`SAME_PLACE` of
    ``radius_m`` of it is a place visited n times (:func:`place_visits`), and stands for a cone
    ``n * weight_m * max(0, 1 - d / radius_m)`` at distance d;
    a candidate pays for the highest cone over it. So a way driven once costs up to
    ``weight_m`` wherever along it, however densely it was planned on (its cones overlap but do
    not add up, so the way back out of a dead end is not priced as a wall), while a place the
    robot planned from again and again costs ``weight_m`` more each time, which breaks a cycle
    among near-equal choices. ``visits`` is :func:`place_visits` of the visited points, computed
    here when None (a GA scoring generation after generation passes it once computed).
    """
    r = np.asarray(r, dtype=float)
    visited = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
    if len(visited) == 0 or weight_m == 0.0:
        return np.zeros(r.shape[:-1])
    visits = place_visits(visited, radius_m) if visits is None else visits
    d = np.linalg.norm(r[..., None, :] - visited, axis=-1)
    return weight_m * (visits * np.clip(1.0 - d / radius_m, 0.0, None)).max(axis=-1)


class FrontierLine:
    """
    Frontier positions as one line, parametrised by ``u`` in [0, 1] along its length.

    ``points`` (P, 2) [m] are the beams' positions in order, ``owner`` (P,) the arc of each,
    ``values`` (P,) a fitness term known only at them. Two consecutive positions of one arc at
    most ``max_gap_m`` apart are joined: between them the line runs straight and the values are
    interpolated. Elsewhere (another arc, or positions left out between them as unreachable) it
    jumps: the stretch between the two stands for the nearer of them.
    """

    def __init__(self, points: np.ndarray, owner: np.ndarray, values: np.ndarray,
                 max_gap_m: float):
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        self.owner = np.asarray(owner)
        self.values = np.asarray(values, dtype=float)
        steps = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.joined = (self.owner[1:] == self.owner[:-1]) & (steps <= max_gap_m)
        # A jump counts as one typical step, so that both its ends get their share of u.
        typical = float(np.median(steps[self.joined])) if self.joined.any() else 1.0
        self.cumulative = np.concatenate([[0.0], np.cumsum(np.where(self.joined, steps,
                                                                    typical))])

    def __len__(self) -> int:
        """Return the number of beam positions on the line."""
        return len(self.points)

    def u_of_positions(self) -> np.ndarray:
        """Return the parameter u of each beam position."""
        total = self.cumulative[-1]
        return self.cumulative / total if total > 0.0 else np.zeros(len(self.points))

    def at(self, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the points (N, 2), interpolated values (N,) and owners (N,) at each u (N,)."""
        u = np.clip(np.asarray(u, dtype=float).reshape(-1), 0.0, 1.0)
        if len(self.points) == 1:
            n = len(u)
            return np.repeat(self.points, n, axis=0), np.repeat(self.values, n), \
                np.repeat(self.owner, n)
        length = u * self.cumulative[-1]
        k = np.clip(np.searchsorted(self.cumulative, length, side='right') - 1, 0,
                    len(self.points) - 2)
        t = (length - self.cumulative[k]) / (self.cumulative[k + 1] - self.cumulative[k])
        t = np.where(self.joined[k], t, np.rint(t))  # a jump: the nearer end
        points = self.points[k] + t[:, None] * (self.points[k + 1] - self.points[k])
        values = self.values[k] + t * (self.values[k + 1] - self.values[k])
        return points, values, np.where(t < 0.5, self.owner[k], self.owner[k + 1])


def ga_minimise(fitness, seeds_u: np.ndarray, config: GAConfig, stream: int) -> float:
    """
    Return the position u in [0, 1] that a GA finds best for ``fitness``.

    ``fitness`` maps an array of u (N,) to values (N,) in one call. Individuals are bit strings
    of :data:`GENE_BITS` bits, a position u = code / (2^bits - 1), held as the rows of one array
    so that a generation is bred in a few array operations: binary tournament selection,
    one-point crossover of consecutive pairs, bit-flip mutation (DEAP's operators over rows,
    :mod:`ehpf_ros.learning.genetic`), the best so far kept (elitism). The
    population starts on ``seeds_u`` (the beam positions, as the paper's population), spread
    evenly when there are more than ``config.population``, random genes for the rest. It stops
    after ``config.generations``, or once the best has not improved for
    ``config.stall_generations``. ``stream`` separates the random streams of the GAs of one
    planning step: each draws from a numpy generator seeded with ``(config.seed, stream)``, so
    that it is reproducible whatever else draws.
    """
    bits = GENE_BITS
    place_values = 2 ** np.arange(bits - 1, -1, -1)
    top = float(2 ** bits - 1)
    size = config.population
    rng = np.random.default_rng((config.seed, stream))

    def decode(genes) -> np.ndarray:
        return (genes.astype(np.int64) @ place_values) / top

    seeds_u = np.asarray(seeds_u, dtype=float).reshape(-1)
    if len(seeds_u) > size:
        seeds_u = seeds_u[np.rint(np.linspace(0, len(seeds_u) - 1, size)).astype(int)]
    codes = np.rint(seeds_u * top).astype(np.int64)
    genes = rng.integers(0, 2, size=(size, bits), dtype=np.uint8)
    genes[:len(codes)] = (codes[:, None] >> np.arange(bits - 1, -1, -1)) & 1
    values = np.asarray(fitness(decode(genes)), dtype=float)
    champion = int(np.argmin(values))
    best, best_fitness = genes[champion].copy(), float(values[champion])
    stall = 0
    for _ in range(config.generations):
        genes = genes[select_tournament_rows(values, size, TOURNAMENT_SIZE, rng=rng)]
        genes = flip_bits_rows(cross_one_point_rows(genes, config.crossover, rng=rng),
                               config.mutation, rng=rng)
        genes[0] = best  # elitism: the best so far survives
        values = np.asarray(fitness(decode(genes)), dtype=float)
        champion = int(np.argmin(values))
        if values[champion] < best_fitness:
            best, best_fitness = genes[champion].copy(), float(values[champion])
            stall = 0
        else:
            stall += 1
            if stall >= config.stall_generations:
                break
    return float(decode(best[None, :])[0])


def search_line(line: FrontierLine, exact_terms, problem: LocalProblem, config: GAConfig,
                stream: int) -> tuple[np.ndarray, float, int]:
    """
    Return the best point of a frontier line, its fitness and its arc: by GA, or exhaustively.

    Fitness is the line's interpolated values plus ``exact_terms`` (points (N, 2) -> (N,)),
    and :data:`UNREACHABLE_COST_M` where a point between two beams is not a reachable cell.
    ``config.exhaustive`` takes the least among the beams' own positions.
    """
    if config.exhaustive or len(line) == 1:
        table = line.values + exact_terms(line.points)
        pick = int(np.argmin(table))
        return line.points[pick], float(table[pick]), int(line.owner[pick])

    def fitness(u):
        points, values, _ = line.at(u)
        unreachable = np.where(problem.is_reachable(points), 0.0, UNREACHABLE_COST_M)
        return values + exact_terms(points) + unreachable

    u = ga_minimise(fitness, line.u_of_positions(), config, stream)
    points, _, owner = line.at([u])
    return points[0], float(fitness(np.array([u]))[0]), int(owner[0])


def quadrant_of(robot_xy, points: np.ndarray) -> np.ndarray:
    """Return the quadrant 0..3 (counter-clockwise from +x) of each point around the robot."""
    d = np.asarray(points, float) - np.asarray(robot_xy, float)
    angle = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2.0 * math.pi)
    return np.minimum((angle // QUADRANT_RAD).astype(int), 3)


def line_of_sight_point(problem: LocalProblem, goal_xy, usable_arcs,
                        penalty) -> ProjectedPoint | None:
    """
    Return where the free line of sight towards the goal meets the frontier, if it does.

    Not where that point was visited before (``penalty`` of it positive): the line of sight
    would lead the robot back into a pocket it has left, the oscillation the penalty prevents.
    """
    robot = problem.robot_xy
    towards = np.asarray(goal_xy, float) - robot
    distance = float(np.linalg.norm(towards))
    if distance <= problem.usable_radius_m or not usable_arcs:
        return None
    q = robot + towards / distance * problem.usable_radius_m
    if penalty(q[None, :])[0] > 0.0 or not problem.line_is_reachable(robot, q):
        return None
    # q must lie on a free arc, not merely be free: then the beams saw nothing beyond it.
    tolerance = 2.0 * problem.grid.resolution
    for index in usable_arcs:
        gaps = np.linalg.norm(problem.arcs[index].points - q, axis=1)
        if gaps.min() <= tolerance:
            return ProjectedPoint((float(q[0]), float(q[1])), ProjectionMethod.LINE_OF_SIGHT,
                                  index, float(fitness_eq5(robot, q, goal_xy)))
    return None


def choose_projected_point(problem: LocalProblem, goal_xy, visited_xy, config: GAConfig,
                           excluded_arcs=(), known_hits=None, bounds=None,
                           known_cache: KnownGeometryCache | None = None,
                           ahead=None) -> ProjectedPoint | None:
    """
    Return q_p for this scan, or None when no free arc is left (stuck, or the goal unreachable).

    ``visited_xy`` (V, 2) are points already visited this attempt (scan positions, earlier
    q_p); ``excluded_arcs`` are indices into ``problem.arcs`` not to be chosen (a frontier that
    brought no progress). ``known_hits`` (H, 2), the returns of the earlier scans
    (:attr:`ehpf_ros.learning.sensed_map.SensedMap.returns`), turn on the look at the known
    geometry (:class:`KnownGeometry`, with this scan's hits added): the second term of eqs. 5
    and 6 becomes the way round the known obstacles instead of the straight distance, and the
    line of sight is taken only where its straight way on to the goal is clear of them. None
    keeps the paper's purely local choice.
    ``bounds`` (xmin, ymin, xmax, ymax) [m] are the outer walls, known before any scan.
    ``known_cache`` shares the known geometry with another choice on the same scan.
    ``ahead`` (2,): only positions on its side of the robot are candidates (None: all).
    """
    robot = problem.robot_xy
    goal = np.asarray(goal_xy, dtype=float)
    if (np.linalg.norm(goal - robot) <= problem.sensor_range_m
            and problem.is_reachable(goal[None, :])[0]):
        return ProjectedPoint((float(goal[0]), float(goal[1])), ProjectionMethod.GOAL, None,
                              float(np.linalg.norm(goal - robot)))
    usable = [i for i in range(len(problem.arcs)) if i not in set(excluded_arcs)]
    terms = ChoiceTerms.of(problem, goal, visited_xy, config, known_hits, bounds, known_cache)
    known, penalty, way_on, eq5_terms = terms.known, terms.penalty, terms.way_on, terms.leg

    sight = line_of_sight_point(problem, goal, usable, penalty)
    if sight is not None and (known is None or known.clear_to_goal(np.array([sight.xy]))[0]):
        return sight
    if not usable:
        return None

    positions = np.vstack([problem.arcs[i].points for i in usable])
    owner = np.concatenate([np.full(len(problem.arcs[i].points), i) for i in usable])

    def is_ahead(points):
        return np.ones(len(points), bool) if ahead is None else (points - robot) @ ahead >= 0.0

    keep = is_ahead(positions)
    positions, owner = positions[keep], owner[keep]
    if not len(positions):
        return None

    max_gap = PIECE_GAP_CELLS * problem.grid.resolution
    to_goal = way_on(positions)
    quadrant = quadrant_of(robot, positions)
    best = None  # (fitness, arc index)
    for q in range(4):
        members = np.flatnonzero(quadrant == q)
        if len(members) == 0:
            continue
        line = FrontierLine(positions[members], owner[members], to_goal[members], max_gap)
        _, value, arc_index = search_line(line, eq5_terms, problem, config, stream=q)
        if best is None or value < best[0]:
            best = (value, arc_index)
    arc_index = best[1]
    arc = problem.arcs[arc_index]

    def eq6_terms(points):  # eq. 6: eq. 5's terms and the safety term
        return eq5_terms(points) + obstacle_repulsion(points, arc.obstacle_ends,
                                                      config.obstacle_weight)

    points = arc.points[is_ahead(arc.points)]
    line = FrontierLine(points, np.full(len(points), arc_index), way_on(points), max_gap)
    xy, value, _ = search_line(line, eq6_terms, problem, config, stream=4)
    if known is not None:
        closer = approach_point(problem, known, penalty,
                                best[0] - APPROACH_GAIN * problem.usable_radius_m)
        if closer is not None and is_ahead(np.array([closer.xy]))[0]:
            return closer
    return ProjectedPoint((float(xy[0]), float(xy[1])), ProjectionMethod.GA, arc_index, value)


def fitness_at(problem: LocalProblem, goal_xy, visited_xy, config: GAConfig, points,
               known_hits=None, bounds=None,
               known_cache: KnownGeometryCache | None = None) -> np.ndarray:
    """
    Return eq. 5's fitness [m] of any ``points`` (K, 2), as :func:`choose_projected_point` scores.

    The same terms with the same arguments: the distance from the robot, the way on to the goal
    (round the known geometry where ``known_hits`` is given) and the visited penalty. For a
    point off the frontier, such as the q_p of a segment being driven, this is what going on
    through it is worth against this scan's choice.
    """
    terms = ChoiceTerms.of(problem, np.asarray(goal_xy, dtype=float), visited_xy, config,
                           known_hits, bounds, known_cache)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return terms.leg(points) + terms.way_on(points)


@dataclass(frozen=True)
class ChoiceTerms:
    """
    The terms of eq. 5 on one scan, as the choice of q_p scores a candidate.

    ``known`` is the known geometry looked at (None: the paper's purely local choice, the way on
    the straight distance); the visited points exclude where the robot stands.
    """

    robot_xy: np.ndarray  # (2,) [m]
    goal: np.ndarray  # (2,) [m]
    known: KnownGeometry | None
    visited_xy: np.ndarray  # (V, 2) [m]
    visited_weight_m: float
    visited_radius_m: float
    visits: np.ndarray  # (V,) place_visits of visited_xy

    @classmethod
    def of(cls, problem: LocalProblem, goal: np.ndarray, visited_xy, config: GAConfig,
           known_hits=None, bounds=None,
           known_cache: KnownGeometryCache | None = None) -> ChoiceTerms:
        """Return the terms for the arguments of :func:`choose_projected_point`."""
        robot = problem.robot_xy
        # Where the robot stands now is not "already visited": only earlier points count.
        visited_xy = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
        visited_xy = visited_xy[np.linalg.norm(visited_xy - robot, axis=1)
                                > problem.grid.resolution]
        known = None
        if known_hits is not None:
            known = (known_cache or KnownGeometryCache()).get(
                np.vstack([np.asarray(known_hits, float).reshape(-1, 2), problem.hits]), goal,
                np.vstack([robot[None, :], visited_xy]), problem.robot_radius_m,
                likely_hits=wall_continuations(problem), bounds=bounds)
        radius_m = config.visited_radius_m or problem.usable_radius_m
        return cls(robot, goal, known, visited_xy,
                   config.visited_weight if known is None else config.visited_weight_known,
                   radius_m, place_visits(visited_xy, radius_m))

    def leg(self, points) -> np.ndarray:
        """Return eq. 5's first term, the distance from the robot, and the visited penalty [m]."""
        return np.linalg.norm(points - self.robot_xy, axis=1) + self.penalty(points)

    def penalty(self, points) -> np.ndarray:
        """Return the visited penalty [m] of ``points`` (K, 2) (:func:`visited_penalty`)."""
        return visited_penalty(points, self.visited_xy, self.visited_weight_m,
                               self.visited_radius_m, self.visits)

    def way_on(self, points) -> np.ndarray:
        """Return the way on [m] from ``points`` (K, 2) to the goal: round the known, or direct."""
        to_goal = np.linalg.norm(self.goal - points, axis=1)
        if self.known is not None:
            detour = self.known.cost_to_goal(points)
            if np.isfinite(detour).any():  # else the known obstacles seal the goal off: eq. 5
                to_goal = np.minimum(detour, SEALED_COST_M)
        return to_goal


def approach_without_frontier(problem: LocalProblem, goal_xy, visited_xy, config: GAConfig,
                              known_hits, bounds=None,
                              known_cache: KnownGeometryCache | None = None
                              ) -> ProjectedPoint | None:
    """
    Return a q_p closer to the known way on, for a scan that leaves no frontier arc to take.

    A sensor that reaches every wall round the robot (a long range in a small room) sees the
    door out only as a thin wedge of beams through it, too thin for the disk's free space: the
    scan has no frontier arc, and turning shows no more. The known geometry still counts the
    door open, so the robot gets closer to it (:func:`approach_point`, any reachable cell on a
    way on at all), where the next scan sees through it wide. None without ``known_hits`` or
    where the known obstacles seal the goal off.
    """
    if known_hits is None:
        return None
    terms = ChoiceTerms.of(problem, np.asarray(goal_xy, dtype=float), visited_xy, config,
                           known_hits, bounds, known_cache)
    return approach_point(problem, terms.known, terms.penalty, SEALED_COST_M)


def approach_point(problem: LocalProblem, known: KnownGeometry, penalty,
                   below: float) -> ProjectedPoint | None:
    """
    Return a reachable point that gets closer to the way on, if it beats ``below`` (eq. 5) [m].

    The frontier arcs are only where the beams ran out. Where the known geometry shows the way
    on through a passage that this scan cannot yet show free to its far side (a gap beside a
    wall's end seen at a grazing angle, too narrow on the first look), every arc turns away and
    costs a detour. Then the robot gets closer instead: to the reachable cell, at least
    :data:`APPROACH_MIN_STEP` of the usable radius away, with the least eq. 5 fitness (the known
    way on as its second term) plus the visited penalty, the farthest of the near-equal ones.
    """
    # Candidates on the coarse lattice of the known geometry: finer ones differ by less than
    # its lengths can tell.
    stride = max(1, int(round(known.grid.resolution / problem.grid.resolution)))
    lattice = np.zeros_like(problem.reachable)
    lattice[::stride, ::stride] = True
    cells = np.argwhere(problem.reachable & lattice)
    xy = problem.grid.centre_of(cells)
    step = np.linalg.norm(xy - problem.robot_xy, axis=1)
    keep = step >= min(APPROACH_MIN_STEP * problem.usable_radius_m, APPROACH_STEP_M)
    xy, step = xy[keep], step[keep]
    fitness = step + known.distance_at(xy) + penalty(xy)
    if not len(fitness) or not fitness.min() < below:
        return None
    near_best = np.flatnonzero(fitness <= fitness.min() + APPROACH_TIE_M)
    pick = near_best[np.argmax(step[near_best])]
    return ProjectedPoint((float(xy[pick, 0]), float(xy[pick, 1])), ProjectionMethod.APPROACH,
                          None, float(fitness[pick]))
