"""
DEAP's selection and variation operators, drawing from a random generator the caller owns.

``deap.tools`` draws from the module-level ``random``, which every thread of the process
shares: a thread that draws from it while a GA runs (a Dask worker's event loop samples
``random.sample`` to size what it holds) shifts the GA's stream, and the same seed gives another
result. These operators take a ``random.Random`` and draw from it exactly as DEAP's draw from
the module (same calls, same order), so a generator seeded with s gives what ``random.seed(s)``
gave DEAP, whatever else runs in the process. The GAs of the local problem (the projected
point) and of the route evolution both breed with them.
"""

from __future__ import annotations

from operator import attrgetter
import random


def select_tournament(individuals, k: int, tournsize: int, *, rng: random.Random) -> list:
    """Return k individuals, each the fittest of ``tournsize`` drawn with replacement."""
    fitness = attrgetter('fitness')
    return [max([rng.choice(individuals) for _ in range(tournsize)], key=fitness)
            for _ in range(k)]


def cross_one_point(first, second, *, rng: random.Random):
    """Swap the tails of two sequences after one random cut, in place (``cxOnePoint``)."""
    cut = rng.randint(1, min(len(first), len(second)) - 1)
    first[cut:], second[cut:] = second[cut:], first[cut:]
    return first, second


def mutate_flip_bit(individual, indpb: float, *, rng: random.Random):
    """Flip each gene with probability ``indpb``, in place (``mutFlipBit``)."""
    for i in range(len(individual)):
        if rng.random() < indpb:
            individual[i] = type(individual[i])(not individual[i])
    return individual,


def mutate_gaussian(individual, mu: float, sigma: float, indpb: float, *, rng: random.Random):
    """Add a normal draw N(mu, sigma) to each gene with probability ``indpb`` (``mutGaussian``)."""
    for i in range(len(individual)):
        if rng.random() < indpb:
            individual[i] += rng.gauss(mu, sigma)
    return individual,
