"""
The campaign: the same rows on a local Dask cluster as one by one, resuming, retries, arguments.

Two small worlds x one mode x two attempts are run once for the module, one by one in this
process and on a local cluster of two workers (about a minute on two busy cores).
"""

import json
import math
import shutil

import pytest

from ehpf_ros.evaluation import campaign
from ehpf_ros.evaluation.campaign import (build_tasks, DOMAIN_IDS, file_world, read_results,
                                          run_campaign, run_here, run_on_dask, run_state,
                                          run_task, RunState, Task)
from ehpf_ros.evaluation.campaign_report import ROW_FIELDS, without_timing
from ehpf_ros.evaluation.experiment import RESULTS_FILE

CAMPAIGN = [pytest.mark.slow, pytest.mark.ros]
ATTEMPTS = 2
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
# A wall across a 4 m x 3 m box, from the floor (a) or the ceiling (b): a run takes seconds.
TINY_WORLD = """name: {name}
bounds: [0.0, 0.0, 4.0, 3.0]
wall_thickness: 0.1
walls:
  - [2.0, {wall_from}, 2.0, {wall_to}]
robot: {{radius: 0.2}}
start: [0.6, {y}, 0.0]
goal: [3.4, {y}]
sensor: {{range: 1.5, fov_deg: 360, beams: 180}}
"""


def tiny_worlds(folder):
    """Write the two small worlds into ``folder``; return the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, wall_from, wall_to, y in (('tiny_a', 0.0, 1.6, 0.8), ('tiny_b', 3.0, 1.4, 2.2)):
        (folder / f'{name}.yaml').write_text(TINY_WORLD.format(
            name=name, wall_from=wall_from, wall_to=wall_to, y=y))
    return folder


def tasks_in(out, worlds_folder):
    """Return the module's tasks, writing into ``out``."""
    worlds = [file_world(path) for path in sorted(worlds_folder.glob('*.yaml'))]
    return build_tasks(worlds, ('explore',), (0,), ATTEMPTS, out)


def never_entered():
    """Fail: the runner of a campaign that must have nothing to run."""
    raise AssertionError('the campaign started runs although every run was done or failed')


@pytest.fixture(scope='module', name='runs')
def runs_fixture(tmp_path_factory):
    """Run the small campaign one by one and on a local cluster of two workers."""
    root = tmp_path_factory.mktemp('campaign')
    worlds = tiny_worlds(root / 'worlds')
    here = root / 'here'
    sequential = run_campaign(tasks_in(here, worlds), here, run_here())
    cluster_out = root / 'cluster'
    cluster = run_campaign(tasks_in(cluster_out, worlds), cluster_out,
                           run_on_dask(workers=2))
    return {'root': root, 'worlds': worlds, 'here': here, 'sequential': sequential,
            'cluster': cluster, 'cluster_out': cluster_out}


@pytest.mark.slow
@pytest.mark.ros
def test_a_local_cluster_gives_the_rows_of_the_runs_one_by_one(runs):
    """Two workers, each on a campaign DDS domain: every row but the wall times is the same."""
    sequential, cluster = runs['sequential'], runs['cluster']
    assert (sequential.ran, cluster.ran, sequential.failed, cluster.failed) == (2, 2, 0, 0)
    assert len(cluster.rows) == 2 * ATTEMPTS
    assert without_timing(cluster.rows) == without_timing(sequential.rows)
    assert [(r['world'], r['attempt']) for r in cluster.rows] == [
        ('tiny_a', 1), ('tiny_a', 2), ('tiny_b', 1), ('tiny_b', 2)]
    assert {o['domain'] for o in cluster.outcomes} <= set(DOMAIN_IDS)
    for row in cluster.rows:
        assert row['state'] == 'done' and row['family'] == 'worlds'
        assert not row['reached'] or row['ratio'] == row['length_m'] / row['shortest_m']
        assert math.isfinite(row['run_wall_s']) and row['run_wall_s'] > 0


@pytest.mark.slow
@pytest.mark.ros
def test_the_table_and_figure_hold_a_row_per_run_and_attempt(runs):
    """campaign.csv: the header and four rows in campaign order; campaign.png: a PNG."""
    files = runs['cluster'].files
    lines = files['table'].read_text().splitlines()
    assert lines[0].split(',') == list(ROW_FIELDS)
    assert len(lines) == 1 + 2 * ATTEMPTS
    assert lines[1].startswith('tiny_a,worlds,explore,0,2,1,done,')
    assert files['figure'].read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.slow
@pytest.mark.ros
def test_a_rerun_skips_done_runs_and_retries_a_failed_one_on_request(runs):
    """Done runs are skipped; a failed one stays failed until --retry-failed runs it again."""
    out = runs['root'] / 'resumed'
    shutil.copytree(runs['here'], out)
    tasks = tasks_in(out, runs['worlds'])
    again = run_campaign(tasks, out, never_entered)
    assert (again.skipped, again.ran, again.failed) == (2, 0, 0)
    assert without_timing(again.rows) == without_timing(runs['sequential'].rows)
    (out / 'runs' / 'tiny_b__explore__s0' / RESULTS_FILE).unlink()
    campaign.record_error(tasks[1], 'RuntimeError: the worker died')
    kept = run_campaign(tasks, out, never_entered)
    assert (kept.skipped, kept.ran, kept.failed) == (2, 0, 1)
    assert [r['state'] for r in kept.rows] == ['done', 'done', 'failed', 'failed']
    assert not any(r['reached'] for r in kept.rows[2:])
    assert kept.rows[2]['message'] == 'RuntimeError: the worker died'
    retried = run_campaign(tasks, out, run_here(), retry_failed=True)
    assert (retried.skipped, retried.ran, retried.failed) == (1, 1, 0)
    assert without_timing(retried.rows) == without_timing(runs['sequential'].rows)


def test_a_run_that_raises_fails_with_its_message_and_no_results(tmp_path):
    """A world file gone before its run: error.txt says why, the state is failed."""
    task = Task(0, 'gone', 'files', str(tmp_path / 'gone.yaml'), 'explore', 0, 1,
                str(tmp_path / 'runs' / 'gone__explore__s0'))
    outcome = run_task(task)
    assert outcome['state'] == 'failed' and 'gone.yaml' in outcome['message']
    assert outcome['domain'] == DOMAIN_IDS[0]
    assert run_state(task)[0] is RunState.FAILED


def test_half_written_or_foreign_results_do_not_count_as_done(tmp_path):
    """A truncated results.json, or one of another seed or attempt count, leaves a run pending."""
    worlds = tiny_worlds(tmp_path / 'worlds')
    task = tasks_in(tmp_path / 'out', worlds)[0]
    results_file = tmp_path / 'out' / 'runs' / 'tiny_a__explore__s0' / RESULTS_FILE
    results_file.parent.mkdir(parents=True)
    assert run_state(task)[0] is RunState.PENDING
    attempt = {'attempt': 1, 'reached_goal': True, 'collisions': 0, 'path_length_m': 4.0,
               'min_clearance_m': 0.1, 'local_fields': 3, 'projected_points': [], 'path': [],
               'sim_time_s': 10.0, 'wall_time_s': 2.0, 'end': 'reached the goal'}
    results = {'world': 'tiny_a', 'seed': 0, 'mode': 'explore', 'shortest_path_m': 3.5,
               'attempts': [attempt, dict(attempt, attempt=2)], 'attempts_planned': ATTEMPTS,
               'global_hpf': {'path_length_m': None, 'min_clearance_m': None, 'solve_ms': 1.0,
                              'path': []}}
    text = json.dumps(results)
    results_file.write_text(text)
    assert run_state(task)[0] is RunState.DONE and read_results(task) == results
    results_file.write_text(text[:len(text) // 2])
    assert run_state(task)[0] is RunState.PENDING
    for foreign in ({'seed': 1}, {'attempts_planned': 3}, {'mode': 'conservative'}):
        results_file.write_text(json.dumps(dict(results, **foreign)))
        assert run_state(task)[0] is RunState.PENDING, foreign
    cut = dict(attempt, attempt=2, reached_goal=False,
               end='exceeded the wall-time bound (300 s wall time)')
    results_file.write_text(json.dumps(dict(results, attempts=[attempt, cut])))
    state, message = run_state(task)
    assert state is RunState.FAILED and 'wall-time bound' in message


def test_arguments_build_every_combination_and_refuse_what_cannot_run(tmp_path):
    """Worlds x modes x seeds in order, generated worlds written; clear errors otherwise."""
    worlds = tiny_worlds(tmp_path / 'worlds')
    out = tmp_path / 'out'
    args, tasks = campaign.parse_arguments([
        '--out', str(out), '--generate', 'trap:1', '--world-dir', str(worlds),
        '--seeds', '0,3', '--attempts', '2'])
    assert args.modes == ('explore', 'conservative') and len(tasks) == 3 * 2 * 2
    assert [t.index for t in tasks] == list(range(12))
    assert tasks[0].family == 'trap' and (out / 'worlds' / f'{tasks[0].world}.yaml').exists()
    assert (tasks[1].mode, tasks[1].seed, tasks[4].world) == ('explore', 3, 'tiny_a')
    assert tasks[5].out_dir.endswith('tiny_a__explore__s3')
    bad = [[], ['--generate', 'trap'], ['--generate', 'volcano:2'], ['--generate', 'trap:0'],
           ['--world-dir', str(tmp_path / 'empty')], ['--world', str(tmp_path / 'none.yaml')],
           ['--world-dir', str(worlds), '--modes', 'greedy'],
           ['--world-dir', str(worlds), '--seeds', '1,x'],
           ['--world-dir', str(worlds), '--attempts', '0'],
           ['--world-dir', str(worlds), '--workers', '2', '--scheduler', 'tcp://h:8786'],
           ['--world-dir', str(worlds), '--world', str(worlds / 'tiny_a.yaml')]]
    (tmp_path / 'empty').mkdir()
    for argv in bad:
        with pytest.raises(SystemExit) as exit_info:
            campaign.parse_arguments(['--out', str(out), *argv])
        assert exit_info.value.code == 2, argv


def test_the_local_cluster_workers_keep_glibc_trim_default_and_no_profiler():
    """The local cluster drops Dask's 64 KiB glibc trim threshold and its stack sampler."""
    import dask
    from distributed import Client, LocalCluster

    def worker_view():
        import os
        return (os.environ.get('MALLOC_TRIM_THRESHOLD_'), os.environ.get('OMP_NUM_THREADS'),
                dask.config.get('distributed.worker.profile.enabled'))

    assert 'MALLOC_TRIM_THRESHOLD_' in dask.config.get('distributed.nanny.pre-spawn-environ')
    with dask.config.set(campaign.local_cluster_settings()), LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
            memory_limit=0) as cluster, Client(cluster) as client:
        views = client.run(worker_view)
    assert list(views.values()) == [(None, '1', False)]
