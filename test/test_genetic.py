"""Tests of genetic.py: DEAP's operators on a generator of the caller's own."""

import random

from deap import base, creator, tools

from ehpf_ros.learning.genetic import (cross_one_point, mutate_flip_bit, mutate_gaussian,
                                       select_tournament)

if not hasattr(creator, 'TestGeneticFitness'):
    creator.create('TestGeneticFitness', base.Fitness, weights=(-1.0,))
    creator.create('TestGeneticIndividual', list, fitness=creator.TestGeneticFitness)


def population(n=12, genes=8):
    """Return n bit-string individuals, individual i of fitness (i * 7) % n (minimised)."""
    individuals = []
    for i in range(n):
        individual = creator.TestGeneticIndividual((i >> b) & 1 for b in range(genes))
        individual.fitness.values = ((i * 7) % n,)
        individuals.append(individual)
    return individuals


def breed(select, cross, flip, gauss, draw):
    """Return what a run of every operator gives, drawing as ``draw`` says."""
    chosen = [list(x) for x in select(population(), 10, 3)]
    pairs = [cross(list(a), list(b)) for a, b in zip(chosen[::2], chosen[1::2])]
    flipped = [flip(list(x), 0.3)[0] for x in chosen]
    moved = gauss([0.0] * 6, 0.0, 0.5, 0.7)[0]
    return chosen, pairs, flipped, moved, draw()


def test_the_operators_draw_as_deaps_from_a_generator_seeded_alike():
    """Seeded alike, the generator's operators give DEAP's own results, draw for draw."""
    random.seed(3)
    deaps = breed(tools.selTournament, tools.cxOnePoint, tools.mutFlipBit,
                  lambda x, mu, sigma, p: tools.mutGaussian(x, mu, sigma, p), random.random)
    rng = random.Random(3)
    ours = breed(lambda xs, k, size: select_tournament(xs, k, size, rng=rng),
                 lambda a, b: cross_one_point(a, b, rng=rng),
                 lambda x, p: mutate_flip_bit(x, p, rng=rng),
                 lambda x, mu, sigma, p: mutate_gaussian(x, mu, sigma, p, rng=rng), rng.random)
    assert ours == deaps
    assert any(f != c for f, c in zip(deaps[2], deaps[0]))  # the mutation did flip genes


def test_the_operators_leave_the_module_level_random_alone():
    """Draws from the module-level random, as another thread makes them, change nothing."""
    def run(rng, interleave):
        individuals = population()
        out = []
        for _ in range(20):
            interleave()
            out.append([list(x) for x in select_tournament(individuals, 4, 3, rng=rng)])
            out.append(mutate_gaussian([1.0, 2.0], 0.0, 1.0, 0.5, rng=rng)[0])
        return out

    random.seed(11)
    state = random.getstate()
    quiet = run(random.Random(4), lambda: None)
    assert random.getstate() == state
    assert run(random.Random(4), random.random) == quiet
