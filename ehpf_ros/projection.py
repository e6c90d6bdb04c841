"""
The projected point q_p: the goal, the line of sight, or the genetic searches of eqs. 5 and 6.

The order follows the paper's section 2.2: if the goal is inside the sensed region and
reachable, the segment ends at the goal; else if the line of sight towards the goal reaches the
frontier through free space, q_p is where it meets the frontier (at the usable radius, a little
inside the rim so that the disk fits); else a GA runs in each quadrant around the robot over the
frontier positions there (fitness eq. 5), the best quadrant's via point picks an arc, and a
second GA moves q_p along that arc (fitness eq. 6) away from the obstacles that bound it.

The GAs follow the paper's Matlab toolbox set-up: 50 individuals, crossover 0.7, mutation
0.001, each individual a bit string that encodes one of the frontier positions (50 per arc,
whatever its size). Fitness values are looked up in a table computed once per GA with numpy;
DEAP does the selection, crossover and mutation. Its operators draw from the global ``random``
module, so each GA seeds it from :attr:`GAConfig.seed` and restores its state afterwards.

Points already visited count against a candidate (:func:`visited_penalty`), added to both
fitness functions, so that the robot does not oscillate between two frontiers.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from enum import Enum

from deap import base, creator, tools
import numpy as np

from ehpf_ros.local_problem import LocalProblem

QUADRANT_RAD = math.pi / 2.0
TOURNAMENT_SIZE = 2  # binary tournaments

if not hasattr(creator, 'EhpfFitnessMin'):
    creator.create('EhpfFitnessMin', base.Fitness, weights=(-1.0,))
if not hasattr(creator, 'EhpfViaPoint'):
    creator.create('EhpfViaPoint', list, fitness=creator.EhpfFitnessMin)


class ProjectionMethod(Enum):
    """How q_p was chosen."""

    GOAL = 'goal'
    LINE_OF_SIGHT = 'line_of_sight'
    GA = 'ga'


@dataclass(frozen=True)
class GAConfig:
    """
    Parameters of the two genetic searches and of the fitness terms.

    ``mutation`` is the per-bit flip probability. A GA stops after ``generations``, or earlier
    once the best fitness has not improved for ``stall_generations`` (as Matlab's StallGenLimit).
    ``obstacle_weight`` [m^2] scales the paper's 1/|r - r_obst| term of eq. 6 (1 in the paper);
    ``visited_weight`` [m] and ``visited_radius_m`` shape :func:`visited_penalty`; the radius
    defaults to the problem's usable radius (one step), so the whole way back is penalised.
    ``exhaustive`` takes the exact minimum of each fitness table instead of running the GA: the
    tables hold only 50 positions per arc, so this gives the GA's answer at a fraction of its
    cost; the paper's GA stays the default.
    """

    population: int = 50
    crossover: float = 0.7
    mutation: float = 0.001
    generations: int = 20
    seed: int = 0
    positions_per_arc: int = 50
    stall_generations: int = 4
    obstacle_weight: float = 0.1  # [m^2]
    visited_weight: float = 3.0  # [m]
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


def fitness_eq6(q_prev, r, q_next, r_obst, obstacle_weight: float = 1.0) -> np.ndarray:
    """
    Return eq. 6: |q_prev - r| + |r - q_next| + sum over k of w / |r - r_obst_k|.

    ``r_obst`` holds the obstacle ends of the arc (K, 2), the hit points of the beams that bound
    the free run on either side: the paper's "obstacles that limit the arc". The term is summed
    over both ends so that q_p keeps away from each; a full free circle has none. The online
    planner takes q_next = the goal, since q_{p+1} is not known yet. ``obstacle_weight`` is w
    [m^2] (1 in the paper, whose eq. 6 adds metres and inverse metres).
    """
    r = np.asarray(r, dtype=float)
    ends = np.asarray(r_obst, dtype=float).reshape(-1, 2)
    repulsion = np.zeros(r.shape[:-1])
    for end in ends:
        repulsion = repulsion + obstacle_weight / np.maximum(
            np.linalg.norm(r - end, axis=-1), np.finfo(float).eps)
    return fitness_eq5(q_prev, r, q_next) + repulsion


def visited_penalty(r, visited_xy, weight_m: float, radius_m: float) -> np.ndarray:
    """
    Return the penalty [m] of candidates r near points already visited.

    Each visited point adds ``weight_m * max(0, 1 - d / radius_m)`` at distance d: a cone that
    is ``weight_m`` on the point and zero from ``radius_m`` on, so a frontier position on the
    way back costs as much as ``weight_m`` of extra path and the robot does not oscillate.
    """
    r = np.asarray(r, dtype=float)
    visited = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
    if len(visited) == 0 or weight_m == 0.0:
        return np.zeros(r.shape[:-1])
    d = np.linalg.norm(r[..., None, :] - visited, axis=-1)
    return weight_m * np.clip(1.0 - d / radius_m, 0.0, None).sum(axis=-1)


def arc_positions(points: np.ndarray, count: int) -> np.ndarray:
    """Return ``count`` positions spread evenly (by index) over an arc's points, ends kept."""
    index = np.rint(np.linspace(0, len(points) - 1, count)).astype(int)
    return points[index]


def ga_minimise(table: np.ndarray, config: GAConfig, stream: int) -> int:
    """
    Return the index of the position that a DEAP GA finds best in a table of fitness values.

    Individuals are bit strings decoding to an index into ``table``. ``stream`` separates the
    random streams of different GAs of one planning step, so that each is reproducible. With
    ``config.exhaustive`` the exact minimum is returned without a GA.
    """
    n = len(table)
    if n == 1:
        return 0
    if config.exhaustive:
        return int(np.argmin(table))
    bits = max(2, math.ceil(math.log2(n)))
    scale = n / 2 ** bits
    values = table.tolist()

    def decode(individual) -> int:
        return min(n - 1, int(int(''.join('1' if bit else '0' for bit in individual), 2) * scale))

    def evaluate(individual):
        individual.fitness.values = (values[decode(individual)],)
        return individual

    def copy(individual):
        twin = creator.EhpfViaPoint(individual)
        twin.fitness.values = individual.fitness.values
        return twin

    saved = random.getstate()
    random.seed(config.seed * 1_000_003 + stream)
    try:
        population = [evaluate(creator.EhpfViaPoint(random.getrandbits(1) for _ in range(bits)))
                      for _ in range(config.population)]
        best = copy(tools.selBest(population, 1)[0])
        stall = 0
        for _ in range(config.generations):
            offspring = [copy(ind) for ind in
                         tools.selTournament(population, len(population), TOURNAMENT_SIZE)]
            for a, b in zip(offspring[::2], offspring[1::2]):
                if random.random() < config.crossover:
                    tools.cxOnePoint(a, b)
                    evaluate(a)
                    evaluate(b)
            for individual in offspring:
                before = list(individual)
                tools.mutFlipBit(individual, config.mutation)
                if individual != before:
                    evaluate(individual)
            offspring[0] = copy(best)  # elitism: the best so far survives
            population = offspring
            champion = tools.selBest(population, 1)[0]
            if champion.fitness.values[0] < best.fitness.values[0]:
                best, stall = copy(champion), 0
            else:
                stall += 1
                if stall >= config.stall_generations:
                    break
        return decode(best)
    finally:
        random.setstate(saved)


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
                           excluded_arcs=()) -> ProjectedPoint | None:
    """
    Return q_p for this scan, or None when no free arc is left (stuck, or the goal unreachable).

    ``visited_xy`` (V, 2) are points already visited this attempt (scan positions, earlier
    q_p); ``excluded_arcs`` are indices into ``problem.arcs`` not to be chosen (a frontier that
    brought no progress).
    """
    robot = problem.robot_xy
    goal = np.asarray(goal_xy, dtype=float)
    if (np.linalg.norm(goal - robot) <= problem.sensor_range_m
            and problem.is_reachable(goal[None, :])[0]):
        return ProjectedPoint((float(goal[0]), float(goal[1])), ProjectionMethod.GOAL, None,
                              float(np.linalg.norm(goal - robot)))
    usable = [i for i in range(len(problem.arcs)) if i not in set(excluded_arcs)]
    radius = config.visited_radius_m or problem.usable_radius_m
    # Where the robot stands now is not "already visited": only earlier points count.
    visited_xy = np.asarray(visited_xy, dtype=float).reshape(-1, 2)
    visited_xy = visited_xy[np.linalg.norm(visited_xy - robot, axis=1) > problem.grid.resolution]

    def penalty(points):
        return visited_penalty(points, visited_xy, config.visited_weight, radius)

    sight = line_of_sight_point(problem, goal, usable, penalty)
    if sight is not None:
        return sight
    if not usable:
        return None

    positions = [arc_positions(problem.arcs[i].points, config.positions_per_arc) for i in usable]
    owner = np.concatenate([np.full(len(p), i) for i, p in zip(usable, positions)])
    positions = np.vstack(positions)
    quadrant = quadrant_of(robot, positions)
    best = None  # (fitness, position index)
    for q in range(4):
        members = np.flatnonzero(quadrant == q)
        if len(members) == 0:
            continue
        table = fitness_eq5(robot, positions[members], goal) + penalty(positions[members])
        pick = ga_minimise(table, config, stream=q)
        if best is None or table[pick] < best[0]:
            best = (float(table[pick]), members[pick])
    arc_index = int(owner[best[1]])
    arc = problem.arcs[arc_index]
    along = arc_positions(arc.points, config.positions_per_arc)
    table = (fitness_eq6(robot, along, goal, arc.obstacle_ends, config.obstacle_weight)
             + penalty(along))
    chosen = ga_minimise(table, config, stream=4)
    xy = along[chosen]
    return ProjectedPoint((float(xy[0]), float(xy[1])), ProjectionMethod.GA, arc_index,
                          float(table[chosen]))
