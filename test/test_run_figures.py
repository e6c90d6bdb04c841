"""The figures of a run: ratios, backslides and the explore budget (no ROS run)."""

import math

import pytest

from ehpf_ros.evaluation import run_figures
from ehpf_ros.evaluation.run_figures import judge_attempts as judge


def results(shortest, attempts):
    """Return results.json data with (reached, length, collisions) per attempt that ran."""
    return {'shortest_path_m': shortest, 'global_hpf': {'path_length_m': 1.2 * shortest},
            'attempts': [{'attempt': k, 'reached_goal': reached, 'path_length_m': length,
                          'collisions': collisions}
                         for k, (reached, length, collisions) in enumerate(attempts, start=1)]}


def test_an_attempt_backslides_when_longer_than_five_percent_over_the_best_before():
    """1.05 x the best earlier success is allowed; beyond it, or failing after one, is not."""
    backslid, _ = judge([True, True, True], [12.0, 10.0, 10.5], None)
    assert backslid == [False, False, False]
    backslid, _ = judge([True, True, True], [12.0, 10.0, 10.6], None)
    assert backslid == [False, False, True]
    # The best earlier attempt is the yardstick, not the one just before.
    backslid, _ = judge([True, True, True], [10.0, 12.0, 11.0], None)
    assert backslid == [False, True, True]
    backslid, _ = judge([True, False, False], [10.0, math.nan, math.nan], None)
    assert backslid == [False, True, True]
    # Nothing reached before: a failure then is no backslide, a first success neither.
    backslid, _ = judge([False, False, True], [math.nan, math.nan, 30.0], None)
    assert backslid == [False, False, False]


def test_explore_budget_counts_attempts_beyond_one_plus_budget_times_the_best():
    """With a 0.25 budget, 12.6 m after a 10 m attempt is over budget, 12.4 m is not."""
    _, over = judge([True, True, True], [10.0, 12.4, 12.6], 0.25)
    assert over == [False, False, True]
    _, over = judge([True, True, True], [10.0, 12.4, 12.6], None)
    assert over == [False, False, False]
    budget, source = run_figures.explore_budget()
    assert budget > 0 and source


def test_summarise_reads_ratios_from_results_and_fails_attempts_that_did_not_run():
    """Ratios over the shortest path for successes only; a missing attempt counts as failed."""
    row = run_figures.summarise(results(10.0, [(True, 14.0, 1), (True, 10.2, 0)]), 3,
                                'explore', 0.25)
    assert row['ratio1'] == pytest.approx(1.4) and row['ratio2'] == pytest.approx(1.02)
    assert row['reached3'] is False and math.isnan(row['ratio3'])
    assert row['backslide3'] and row['backslide'] and not row['backslide2']
    assert row['collisions'] == 1 and row['ratio_hpf'] == pytest.approx(1.2)
    empty = run_figures.summarise({}, 3, 'conservative', 0.25)
    assert not any(empty[f'reached{k}'] for k in (1, 2, 3)) and not empty['backslide']
