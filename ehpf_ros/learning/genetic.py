"""
DEAP's selection and variation operators, drawing from a random generator the caller owns.

``deap.tools`` draws from the module-level ``random``, which every thread of the process
shares: a thread that draws from it while a GA runs (a Dask worker's event loop samples
``random.sample`` to size what it holds) shifts the GA's stream, and the same seed gives another
result. :func:`select_tournament` and :func:`mutate_gaussian` take a ``random.Random`` and draw
from it exactly as DEAP's draw from the module (same calls, same order), so a generator seeded
with s gives what ``random.seed(s)`` gave DEAP, whatever else runs in the process; the route
evolution breeds with them.

The projected point's GAs run several times a scan on bit strings of a few bytes, where DEAP's
loops over individuals and genes in Python cost more than the fitness itself: the ``*_rows``
operators are DEAP's tournament selection, one-point crossover of consecutive pairs and
bit-flip mutation over a population held as the rows of one array, drawing from a numpy
generator (the same distributions, not the same draws).
"""

from __future__ import annotations

from operator import attrgetter
import random

import numpy as np


def select_tournament(individuals, k: int, tournsize: int, *, rng: random.Random) -> list:
    """Return k individuals, each the fittest of ``tournsize`` drawn with replacement."""
    fitness = attrgetter('fitness')
    return [max([rng.choice(individuals) for _ in range(tournsize)], key=fitness)
            for _ in range(k)]


def mutate_gaussian(individual, mu: float, sigma: float, indpb: float, *, rng: random.Random):
    """Add a normal draw N(mu, sigma) to each gene with probability ``indpb`` (``mutGaussian``)."""
    for i in range(len(individual)):
        if rng.random() < indpb:
            individual[i] += rng.gauss(mu, sigma)
    return individual,


def select_tournament_rows(values: np.ndarray, k: int, tournsize: int, *,
                           rng: np.random.Generator) -> np.ndarray:
    """Return the indices of k winners, each the least of ``tournsize`` drawn (selTournament)."""
    drawn = rng.integers(0, len(values), size=(k, tournsize))
    return drawn[np.arange(k), np.argmin(values[drawn], axis=1)]


def cross_one_point_rows(genes: np.ndarray, probability: float, *,
                         rng: np.random.Generator) -> np.ndarray:
    """
    Return the rows with each consecutive pair's tails swapped after a cut (``cxOnePoint``).

    Each pair is crossed with ``probability``, as DEAP's algorithms apply the operator; the cut
    falls after any gene but the last.
    """
    genes = np.array(genes)
    first, second = np.arange(0, len(genes) - 1, 2), np.arange(1, len(genes), 2)
    crossed = rng.random(len(first)) < probability
    cuts = rng.integers(1, genes.shape[1], size=len(first))
    tails = (np.arange(genes.shape[1])[None, :] >= cuts[:, None]) & crossed[:, None]
    genes[first], genes[second] = (np.where(tails, genes[second], genes[first]),
                                   np.where(tails, genes[first], genes[second]))
    return genes


def flip_bits_rows(genes: np.ndarray, indpb: float, *, rng: np.random.Generator) -> np.ndarray:
    """Return the 0/1 rows with each gene flipped with probability ``indpb`` (``mutFlipBit``)."""
    return genes ^ (rng.random(genes.shape) < indpb).astype(genes.dtype)
