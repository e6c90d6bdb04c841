"""Tests of genetic.py: DEAP's operators on a generator of the caller's own, and over rows."""

import random

from deap import base, creator, tools
import numpy as np

from ehpf_ros.learning.genetic import (cross_one_point_rows, flip_bits_rows, mutate_gaussian,
                                       select_tournament, select_tournament_rows)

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


def breed(select, gauss, draw):
    """Return what a run of every operator gives, drawing as ``draw`` says."""
    chosen = [list(x) for x in select(population(), 10, 3)]
    moved = gauss([0.0] * 6, 0.0, 0.5, 0.7)[0]
    return chosen, moved, draw()


def test_the_operators_draw_as_deaps_from_a_generator_seeded_alike():
    """Seeded alike, the generator's operators give DEAP's own results, draw for draw."""
    random.seed(3)
    deaps = breed(tools.selTournament,
                  lambda x, mu, sigma, p: tools.mutGaussian(x, mu, sigma, p), random.random)
    rng = random.Random(3)
    ours = breed(lambda xs, k, size: select_tournament(xs, k, size, rng=rng),
                 lambda x, mu, sigma, p: mutate_gaussian(x, mu, sigma, p, rng=rng), rng.random)
    assert ours == deaps
    assert any(g != 0.0 for g in deaps[1])  # the mutation did move genes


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


def test_tournaments_over_rows_choose_by_rank_as_deaps_do():
    """
    Binary tournaments with replacement: rank k of n (0 the best) wins ((n-k)^2-(n-k-1)^2)/n^2.

    DEAP's ``selTournament`` and the rows' version both pick by that law, measured over 20 000
    winners each (within 0.02 of every rank's share).
    """
    n, draws = 8, 20_000
    law = ((n - np.arange(n)) ** 2 - (n - np.arange(n) - 1) ** 2) / n ** 2
    values = np.array([5.0, 0.0, 7.0, 2.0, 1.0, 6.0, 3.0, 4.0])  # rank = value
    ours = select_tournament_rows(values, draws, 2, rng=np.random.default_rng(1))
    random.seed(1)
    individuals = population(n)
    for individual, value in zip(individuals, values):
        individual.fitness.values = (value,)
    deaps = [individuals.index(x) for x in tools.selTournament(individuals, draws, 2)]
    for winners in (ours, np.array(deaps)):
        shares = np.bincount(values[winners].astype(int), minlength=n) / draws
        np.testing.assert_allclose(shares, law, atol=0.02)


def test_one_point_crossover_over_rows_swaps_the_tails_of_pairs():
    """Crossed pairs swap their tails after a cut in 1..bits-1; about 0.7 of pairs at 0.7."""
    rng = np.random.default_rng(2)
    genes = rng.integers(0, 2, size=(400, 16), dtype=np.uint8)
    always = cross_one_point_rows(genes, 1.0, rng=np.random.default_rng(3))
    cuts = []
    for a, b, child_a, child_b in zip(genes[::2], genes[1::2], always[::2], always[1::2]):
        cut = next(c for c in range(1, 16) if (np.array_equal(child_a, np.r_[a[:c], b[c:]])
                                               and np.array_equal(child_b, np.r_[b[:c], a[c:]])))
        cuts.append(cut)
    assert set(cuts) == set(range(1, 16))  # every cut occurs, none before the first gene
    np.testing.assert_array_equal(cross_one_point_rows(genes, 0.0, rng=rng), genes)
    sometimes = cross_one_point_rows(genes, 0.7, rng=np.random.default_rng(4))
    changed = (sometimes != genes).any(axis=1)[::2]
    assert 0.6 < changed.mean() < 0.75  # a crossed pair may by chance swap equal tails


def test_bit_flips_over_rows_flip_each_gene_with_its_probability():
    """Over 200 000 genes, 0.01 flips 2 000 +- 4 sigma; 0 flips none; the rows stay 0/1."""
    genes = np.random.default_rng(5).integers(0, 2, size=(2000, 100), dtype=np.uint8)
    flipped = flip_bits_rows(genes, 0.01, rng=np.random.default_rng(6))
    assert abs(int((flipped != genes).sum()) - 2000) < 4 * np.sqrt(2000 * 0.99)
    assert set(np.unique(flipped).tolist()) <= {0, 1}
    np.testing.assert_array_equal(flip_bits_rows(genes, 0.0, rng=np.random.default_rng(7)),
                                  genes)
