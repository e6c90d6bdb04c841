"""
Invalid beams through the real nodes: the simulator's dropout turns beams into NaN (REP 117).

The experiment core runs the lockstep simulator, the planner, the optimiser and the recorder in
one process, here with ``dropout_probability`` set on the simulator. Lost beams are missing
information: the planner must still reach the goal without touching a wall and must never find
the goal unreachable because of them. The lengths are compared with the same world's clean run
(the 15 % is the bound asked of attempt 1 with invalid beams).
"""

from pathlib import Path

import pytest

from ehpf_ros.evaluation.experiment import ExperimentConfig, run_experiment

pytestmark = [pytest.mark.ros, pytest.mark.slow]

LENGTH_SLACK = 1.15  # attempt 1 with lost beams drives at most 15 % more than with clean scans


def first_attempt(tmp_path: Path, world: str, dropout: float, seed: int = 0) -> dict:
    """Run attempt 1 of a world with that share of invalid beams; return its record."""
    run = run_experiment(ExperimentConfig(
        world=world, attempts=1, out_dir=tmp_path / f'{world}_{dropout}_{seed}', seed=seed,
        quiet=True, simulator_overrides={'dropout_probability': dropout}))
    record = run.results['attempts'][0]
    record['message'] = run.message
    return record


@pytest.fixture(scope='module')
def clean_lengths(tmp_path_factory):
    """Return attempt 1's length [m] with clean scans, per world."""
    out = tmp_path_factory.mktemp('clean')
    return {world: first_attempt(out, world, 0.0)['path_length_m']
            for world in ('two_walls', 'house')}


@pytest.mark.parametrize('world, dropout', [('two_walls', 0.1), ('two_walls', 0.3),
                                            ('house', 0.1), ('house', 0.3)])
def test_lost_beams_still_reach_the_goal_clear_of_the_walls(tmp_path, clean_lengths, world,
                                                            dropout):
    """A tenth and three tenths of the beams NaN: the goal, no contact, near the clean length."""
    record = first_attempt(tmp_path, world, dropout)
    ratio = record['path_length_m'] / clean_lengths[world]
    print(f'\n{world} dropout {dropout}: {record["path_length_m"]:.2f} m, {ratio:.3f} x the '
          f'clean {clean_lengths[world]:.2f} m, {record["collisions"]} contacts, '
          f'{record["local_fields"]} local fields')
    assert record['reached_goal'], record['message']
    assert record['collisions'] == 0
    assert ratio <= LENGTH_SLACK


@pytest.mark.parametrize('world', ['two_walls', 'house'])
@pytest.mark.parametrize('seed', [1, 2, 3])
def test_lost_beams_never_make_the_goal_unreachable(tmp_path, world, seed):
    """Other dropout draws (and GA seeds) at 30 %: every one reaches the goal, no contact."""
    record = first_attempt(tmp_path, world, 0.3, seed)
    assert record['reached_goal'], record['message']
    assert record['collisions'] == 0
