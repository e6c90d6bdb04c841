"""
The optimiser's route evolution: from the attempts so far and the sensed map to the next route.

After the paper's section 2.2.1: remove the repeated and back-and-forth moves
of an attempt, take straight moves wherever the map allows, smooth the curves, then let a DEAP
genetic algorithm move the via points (and change their number) to minimise

    cost = length + safety_weight * sum_v 1 / |r_v - r_obst|  (+ unknown_cost_per_m * unknown m)

where the middle term is the safety term of the paper's eq. 6 summed over the via points r_v
(r_obst the nearest sensed obstacle) and the last one is charged only in EXPLORE mode.

Modes (:class:`Mode`):

- CONSERVATIVE, the paper's: a route stays inside sensed free space, and is never longer than
  the previous attempt's driven path (it is seeded with that path's shortcut, the length is a
  constraint, and the best route so far survives every generation).
- EXPLORE, the default, beyond the paper: a route may cross unknown space at a price per metre,
  so that it can try the other side of a wall that an earlier attempt went round the long way.
  It is seeded as well with the cheapest path on the cost grid (free 1 per metre, unknown
  1 + unknown_cost_per_m, blocked impassable; Dijkstra on the 8-connected grid), string-pulled.

Every route is planned on the sensed map inflated by robot radius + ``hard_margin_m`` (hard;
where the only way the robot has driven to the goal is narrower, by the clearance it kept,
down to ``check_margin_m``) and priced extra within radius + ``margin_m`` (soft, so that only a gap
too narrow for that is passed closer); it never crosses a sensed obstacle: :func:`route_is_safe`
at ``check_margin_m`` is checked on each route returned, and when no route passes,
:class:`NoSafeRouteError` is raised. Points are (x, y) [m] in the world frame; routes are
(M, 2) arrays of via points from start to goal, both included.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from deap import base, creator, tools

from ehpf_ros.learning.clearance import HARD_MARGIN_M
from ehpf_ros.learning.genetic import mutate_gaussian, select_tournament
from ehpf_ros.learning.routes import (EvolutionSettings, grid_route, INFEASIBLE_COST,
                                      INFEASIBLE_COST_PER_M, least_clearance, Mode,
                                      remove_loops, resample, route_is_safe, RouteCostModel,
                                      shortcut, smooth_corners)
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.world.model import path_length

LENGTH_CAP_SLACK_M = 1e-9  # [m] float slack on CONSERVATIVE's "never longer" constraint
NARROW_SLACK_M = 0.005  # [m] a route through a narrow way keeps the driven clearance less this


class NoSafeRouteError(RuntimeError):
    """No route from start to goal passes :func:`route_is_safe` on the sensed map."""


@dataclass(frozen=True)
class Attempt:
    """One attempt as the optimiser saw it: its projected points q_p and its driven path."""

    projected_points: np.ndarray  # (K, 2) x, y [m], in the order they were set
    driven_path: np.ndarray  # (P, 2) x, y [m], the odometry trace from start to end
    reached_goal: bool = True

    def __eq__(self, other: object) -> bool:
        """Return whether both hold the same points and outcome."""
        if not isinstance(other, Attempt):
            return NotImplemented
        return (self.reached_goal == other.reached_goal
                and np.array_equal(self.projected_points, other.projected_points)
                and np.array_equal(self.driven_path, other.driven_path))

    __hash__ = None


@dataclass(frozen=True)
class EvolvedRoute:
    """The route for the next attempt: via points (M, 2) from start to goal, and its figures."""

    via_points: np.ndarray  # (M, 2) x, y [m], start first, goal last
    length_m: float  # [m]
    cost: float  # the GA's cost (module docstring), in metres of equivalent length
    crosses_unknown_m: float  # [m] of the route over cells no scan has seen
    # [m] the clearance beyond the radius it was held to: the hard margin, or less through a
    # narrow way the robot drove (:func:`evolve_route`)
    hard_margin_m: float = HARD_MARGIN_M

    def __eq__(self, other: object) -> bool:
        """Return whether both routes have the same points and figures."""
        if not isinstance(other, EvolvedRoute):
            return NotImplemented
        return (np.array_equal(self.via_points, other.via_points)
                and self.hard_margin_m == other.hard_margin_m
                and self.length_m == other.length_m and self.cost == other.cost
                and self.crosses_unknown_m == other.crosses_unknown_m)

    __hash__ = None


# DEAP classes, created once per process (creator registers them globally).
if not hasattr(creator, 'RouteCost'):
    creator.create('RouteCost', base.Fitness, weights=(-1.0,))
if not hasattr(creator, 'ViaGenome'):
    # Interior via points flattened: [x1, y1, x2, y2, ...] [m].
    creator.create('ViaGenome', list, fitness=creator.RouteCost)


def _genome(via: np.ndarray):
    return creator.ViaGenome(np.asarray(via, dtype=float).reshape(-1).tolist())


def _route_of(genome, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    return np.vstack([start, np.asarray(genome, dtype=float).reshape(-1, 2), goal])


def _cx_splice(first, second, rng: random.Random):
    """Cut both parents at the same fraction of their via points and swap the tails."""
    n1, n2 = len(first) // 2, len(second) // 2
    u = rng.random()
    i, j = int(round(u * n1)), int(round(u * n2))
    head1, tail1 = first[:2 * i], first[2 * i:]
    head2, tail2 = second[:2 * j], second[2 * j:]
    first[:] = head1 + tail2
    second[:] = head2 + tail1
    return first, second


def _mut_insert(genome, start: np.ndarray, goal: np.ndarray, sigma: float, limit: int,
                rng: random.Random):
    """Insert a via point near the middle of a random edge of the route."""
    if len(genome) // 2 >= limit:
        return genome,
    route = _route_of(genome, start, goal)
    k = rng.randrange(len(route) - 1)
    middle = 0.5 * (route[k] + route[k + 1])
    point = [middle[0] + rng.gauss(0.0, sigma), middle[1] + rng.gauss(0.0, sigma)]
    genome[2 * k:2 * k] = point
    return genome,


def _mut_delete(genome, rng: random.Random):
    """Delete a random via point."""
    if len(genome) >= 2:
        k = rng.randrange(len(genome) // 2)
        del genome[2 * k:2 * k + 2]
    return genome,


def _evolve_population(seeds: list[np.ndarray], model: RouteCostModel, start: np.ndarray,
                       goal: np.ndarray, length_cap: float, settings: EvolutionSettings,
                       rng: random.Random):
    """Run the GA from the seed routes, drawing from ``rng``; return the best genome found."""
    known = {}  # genome -> cost: with mutation this rare, most offspring repeat a parent

    def evaluate(genome):
        key = tuple(genome)
        if key not in known:
            figures = model.figures(_route_of(genome, start, goal))
            cost = figures['cost']
            excess = figures['length_m'] - length_cap
            if excess > LENGTH_CAP_SLACK_M:
                cost += INFEASIBLE_COST + INFEASIBLE_COST_PER_M * excess
            known[key] = cost
        return known[key],

    toolbox = base.Toolbox()
    toolbox.register('evaluate', evaluate)
    toolbox.register('mate', _cx_splice, rng=rng)
    toolbox.register('mutate', mutate_gaussian, mu=0.0, sigma=settings.mutation_sigma_m,
                     indpb=settings.gene_mutation_probability, rng=rng)
    toolbox.register('insert', _mut_insert, start=start, goal=goal,
                     sigma=settings.mutation_sigma_m, limit=settings.max_via_points, rng=rng)
    toolbox.register('delete', _mut_delete, rng=rng)
    toolbox.register('select', select_tournament, tournsize=settings.tournament_size, rng=rng)

    # The seeds, then jittered copies of them (every coordinate moved) to fill the population.
    population = [_genome(seed[1:-1]) for seed in seeds]
    while len(population) < settings.population:
        parent = toolbox.clone(population[rng.randrange(len(seeds))])
        mutate_gaussian(parent, mu=0.0, sigma=settings.mutation_sigma_m, indpb=1.0, rng=rng)
        population.append(parent)
    population = population[:max(settings.population, len(seeds))]
    for genome in population:
        genome.fitness.values = toolbox.evaluate(genome)
    best = tools.HallOfFame(1)
    best.update(population)

    elite = min(settings.elite, len(population))
    for _ in range(settings.generations):
        chosen = toolbox.select(population, len(population) - elite)
        offspring = [toolbox.clone(g) for g in chosen]
        for a, b in zip(offspring[::2], offspring[1::2]):
            if rng.random() < settings.crossover_probability:
                toolbox.mate(a, b)
                del a.fitness.values, b.fitness.values
        for genome in offspring:
            toolbox.mutate(genome)
            if rng.random() < settings.insert_probability:
                toolbox.insert(genome)
            if rng.random() < settings.delete_probability:
                toolbox.delete(genome)
            del genome.fitness.values
        for genome in offspring:
            genome.fitness.values = toolbox.evaluate(genome)
        population = tools.selBest(population, elite) + offspring
        best.update(population)
    return best[0]


def _seed_routes(attempts: Sequence[Attempt], model: RouteCostModel, start: np.ndarray,
                 goal: np.ndarray, settings: EvolutionSettings) -> list[np.ndarray]:
    """Return the candidate routes: each attempt's loop-free shortcut, and the grid route."""
    def improve(route):
        route = shortcut(route, model)
        route = smooth_corners(route, model, settings.smoothing_cut_m,
                               settings.smoothing_passes)
        return shortcut(route, model)

    candidates = []
    for attempt in list(attempts)[::-1][:settings.attempts_used]:
        for trace in (attempt.driven_path, attempt.projected_points):
            trace = np.asarray(trace, dtype=float).reshape(-1, 2)
            if len(trace) == 0:
                continue
            route = np.vstack([start, trace, goal])
            route = remove_loops(resample(route, settings.resample_step_m),
                                 settings.loop_tolerance_m)
            candidates.append(improve(resample(route, settings.resample_step_m)))
    from_grid = grid_route(model, start, goal)
    if from_grid is not None:
        candidates.append(improve(from_grid))
    if not candidates:
        candidates.append(np.array([start, goal]))
    return candidates


def _as_route(route: np.ndarray, model: RouteCostModel) -> EvolvedRoute:
    figures = model.figures(route)
    return EvolvedRoute(via_points=np.array(route, dtype=float), length_m=figures['length_m'],
                        cost=figures['cost'], crosses_unknown_m=figures['unknown_m'],
                        hard_margin_m=model.hard_margin_m)


def evolve_route(attempts: Sequence[Attempt], sensed_map: SensedMap, start, goal,
                 robot_radius_m: float, mode: Mode | str = Mode.EXPLORE, seed: int = 0,
                 settings: EvolutionSettings = EvolutionSettings(),
                 previous: EvolvedRoute | None = None) -> EvolvedRoute:
    """
    Return the route for the next attempt, evolved from the attempts so far on the sensed map.

    In CONSERVATIVE mode the route is no longer than the driven path of the last attempt that
    reached the goal whenever a feasible route that short exists (that path's own shortcut is
    one when the path lies in sensed free space). ``previous``, the route the last attempt
    followed, is kept (its figures recomputed on the current map) unless it is no longer safe
    or the new route improves on it by ``settings.min_improvement_m``. Deterministic for a given
    seed. Raises :class:`NoSafeRouteError` when no route passes :func:`route_is_safe`.
    """
    route = _evolve_new_route(attempts, sensed_map, start, goal, robot_radius_m, mode, seed,
                              settings)
    if previous is None:
        return route
    mode = Mode.parse(mode)
    model = RouteCostModel(sensed_map, robot_radius_m, settings.hard_margin_m, mode, settings,
                           endpoints=(np.asarray(start, float), np.asarray(goal, float)),
                           margin_m=settings.margin_m)
    points = np.asarray(previous.via_points, dtype=float)
    if (model.figures(points)['forbidden_m'] > 0.0
            or not route_is_safe(points, sensed_map, robot_radius_m, mode)):
        return route
    kept = _as_route(points, model)
    if mode is Mode.CONSERVATIVE:
        better = route.length_m < kept.length_m - settings.min_improvement_m
    else:
        better = route.cost < kept.cost - settings.min_improvement_m
    return route if better else kept


def _evolve_new_route(attempts, sensed_map, start, goal, robot_radius_m, mode, seed, settings):
    """
    Evolve a route from the attempts alone (:func:`evolve_route` without ``previous``).

    Where no seed route keeps the hard margin but the robot has reached the goal through a way
    narrower than that, the route is evolved again with the hard margin lowered to the least
    clearance of the best driven path (:func:`driven_clearance`, less ``NARROW_SLACK_M``), down
    to the check margin: the robot has shown the way passable. The lower margin holds along
    the whole route, where the preferred margin's price still keeps it off the walls.
    """
    mode = Mode.parse(mode)
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    length_cap = math.inf
    finished = [a for a in attempts if a.reached_goal and len(a.driven_path)]
    if mode is Mode.CONSERVATIVE and finished:
        length_cap = path_length(np.vstack([start, finished[-1].driven_path, goal]))

    def margins():
        yield settings.hard_margin_m
        narrow = driven_clearance(finished, sensed_map, robot_radius_m) - NARROW_SLACK_M
        if min(settings.check_margin_m, settings.hard_margin_m) <= narrow \
                < settings.hard_margin_m:
            yield narrow

    for hard in margins():
        model = RouteCostModel(sensed_map, robot_radius_m, hard, mode, settings,
                               endpoints=(start, goal), margin_m=settings.margin_m)
        seeds = _seed_routes(attempts, model, start, goal, settings)
        feasible = [s for s in seeds if model.figures(s)['forbidden_m'] == 0.0]
        if not feasible:
            continue
        shortest_seed = min(path_length(s) for s in feasible)
        # Keep CONSERVATIVE's cap when a seed meets it; otherwise the GA would only chase it.
        cap = length_cap if shortest_seed <= length_cap + LENGTH_CAP_SLACK_M else math.inf
        # A generator of its own: the module-level one is shared with every thread.
        genome = _evolve_population(seeds, model, start, goal, cap, settings,
                                    random.Random(seed))
        # The GA keeps its best and the seeds are feasible, so the fallbacks only guard.
        for route in [_route_of(genome, start, goal)] + sorted(
                feasible, key=lambda s: model.figures(s)['cost']):
            if (model.figures(route)['forbidden_m'] == 0.0
                    and route_is_safe(route, sensed_map, robot_radius_m, mode,
                                      settings.check_margin_m)):
                return _as_route(route, model)
    raise NoSafeRouteError(
        f'no route from ({start[0]:.2f}, {start[1]:.2f}) to ({goal[0]:.2f}, {goal[1]:.2f}) '
        f'keeps the robot (radius {robot_radius_m} m) clear of the sensed obstacles in '
        f'{mode.value} mode: {len(feasible)} of {len(seeds)} seed routes feasible at '
        f'{hard:.3f} m clearance')


def driven_clearance(attempts: Sequence[Attempt], sensed_map: SensedMap,
                     robot_radius_m: float) -> float:
    """Return the most :func:`least_clearance` [m] among the driven paths; -inf without one."""
    return max((least_clearance(a.driven_path, sensed_map, robot_radius_m) for a in attempts
                if len(a.driven_path) > 1), default=-math.inf)
