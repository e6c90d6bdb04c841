"""The suite benchmark's judgement of a run: backslides, budget, figures, rows (no ROS run)."""

import csv

from conftest import load_bench
import pytest


@pytest.fixture(scope='module')
def bench():
    """Load bench/eval_worlds.py as a module."""
    return load_bench('eval_worlds')


def results(shortest, attempts):
    """Return results.json data with (reached, length, collisions) per attempt that ran."""
    return {'shortest_path_m': shortest, 'global_hpf': {'path_length_m': 1.2 * shortest},
            'attempts': [{'attempt': k, 'reached_goal': reached, 'path_length_m': length,
                          'collisions': collisions}
                         for k, (reached, length, collisions) in enumerate(attempts, start=1)]}


def test_group_figures_and_summary_line(bench):
    """Success is a fraction of runs, mean ratios are over successes, worst is the largest."""
    rows = [dict(bench.summarise(results(10.0, attempts), 3, 'explore', 0.25),
                 family='trap', mode='explore')
            for attempts in ([(True, 15.0, 0), (True, 11.0, 0), (True, 10.5, 0)],
                             [(True, 13.0, 2), (True, 14.0, 0), (True, 12.0, 0)],
                             [(False, 20.0, 0)])]
    figures = bench.group_figures(rows, 3)
    assert figures['runs'] == 3 and figures['success1'] == pytest.approx(2 / 3)
    assert figures['success3'] == pytest.approx(2 / 3)
    assert figures['ratio1'] == pytest.approx(1.4) and figures['worst3'] == pytest.approx(1.2)
    assert figures['backslides'] == 1 and figures['collisions'] == 2
    line = bench.summary_line(rows, 'backslide', 'explore', 3)
    assert line.startswith('eval_worlds: suite=backslide mode=explore runs=3 success1=0.67 ')
    assert 'backslides=1 ' in line and 'worst3=1.200 ' in line and 'collisions=2' in line


def test_rows_go_to_csv_in_full_precision(bench, tmp_path):
    """Every key of a row is a column, floats keep every digit, so two benches diff exactly."""
    row = dict(bench.summarise(results(3.0, [(True, 10.0 / 3.0, 0)]), 1, 'explore', 0.25),
               index=0, world='posts_r25_fov270_7', family='posts', mode='explore',
               wall_s=1.0, message='')
    path = bench.write_rows([row], tmp_path / 'eval_rows.csv', 'backslide', 0)
    read = list(csv.DictReader(path.open()))
    assert len(read) == 1 and read[0]['world'] == 'posts_r25_fov270_7'
    assert float(read[0]['ratio1']) == row['ratio1'] and 'index' not in read[0]


def test_arguments_default_to_the_backslide_suite_in_both_modes_and_refuse_strangers(bench):
    """Default: backslide, 60 worlds, explore and conservative, 2 jobs; bad names are refused."""
    args = bench.parse_arguments([])
    assert (args.suite, args.n, args.modes, args.jobs) == (
        'backslide', 60, ('explore', 'conservative'), 2)
    assert bench.parse_arguments(['--suite', 'classic']).n == 12
    assert bench.parse_arguments(['--families', 'posts,trap']).families == ('posts', 'trap')
    for bad in (['--modes', 'greedy'], ['--families', 'clutter'], ['--jobs', '0']):
        with pytest.raises(SystemExit):
            bench.parse_arguments(bad)
