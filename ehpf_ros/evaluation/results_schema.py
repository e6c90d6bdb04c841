"""
The schema of the experiment's results dict (``results.json``), and its check.

The results dict, written by the experiment (keys marked * are required, the rest are for the
figure and may be absent; lengths in metres, times in seconds unless the key says ms)::

    {"world"*: "two_walls", "seed"*: 0, "mode": "explore",
     "scans_published": 781,             # by the simulator, during the whole run
     "shortest_path_m"*: 12.1,           # null when the goal cannot be reached
     "reference_attempt": 3,             # walls come and go: the references are this layout's
     "shortest_path": [[x, y], ...], "straight_line_m": 10.14,
     "attempts"*: [{"attempt"*: 1, "reached_goal"*: true, "collisions"*: 0,
                    "path_length_m"*: 13.9, "min_clearance_m"*: 0.11, "local_fields"*: 9,
                    "projected_points"*: [[x, y], ...], "path"*: [[x, y], ...],
                    "sim_time_s"*: 41.0, "wall_time_s"*: 6.2,
                    "struck": 0,        # a changing world: times a disc ran into it standing
                    "segments": [[[x, y], ...], ...],        # local segments of this attempt
                    "sensed_regions": [[[x, y], ...], ...],  # one polygon per scan
                    "route": [[x, y], ...]}],                # the evolved route it followed
     "global_hpf"*: {"path_length_m"*: 12.6, "min_clearance_m"*: 0.2, "solve_ms"*: 80.0,
                     "path"*: [[x, y], ...]},                # numbers null when it failed
     "local_field_example": {"origin": [x, y], "resolution": 0.05,
                             "potential": [[v or null, ...], ...],   # rows grow with y
                             "streamline": [[x, y], ...], "robot": [x, y],
                             "projected_point": [x, y], "obstacles": [[x, y], ...]}}
"""

from __future__ import annotations

import math
from numbers import Real

# Schema: key -> kind; kinds are 'str', 'int', 'bool', 'number', 'number?' (may be null),
# 'points' (a list of [x, y]), 'list' and 'dict'.
TOP_SCHEMA = {'world': 'str', 'seed': 'int', 'shortest_path_m': 'number?', 'attempts': 'list',
              'global_hpf': 'dict'}
ATTEMPT_SCHEMA = {'attempt': 'int', 'reached_goal': 'bool', 'collisions': 'int',
                  'path_length_m': 'number', 'min_clearance_m': 'number', 'local_fields': 'int',
                  'projected_points': 'points', 'path': 'points', 'sim_time_s': 'number',
                  'wall_time_s': 'number'}
GLOBAL_SCHEMA = {'path_length_m': 'number?', 'min_clearance_m': 'number?', 'solve_ms': 'number',
                 'path': 'points'}
OPTIONAL_ATTEMPT_SCHEMA = {'struck': 'int', 'waited_at': 'points', 'replanned_at': 'points'}
OPTIONAL_TOP_SCHEMA = {'mode': 'str', 'shortest_path': 'points', 'straight_line_m': 'number',
                       'scans_published': 'int', 'reference_attempt': 'int'}


def validate_results(results) -> list[str]:
    """Return the schema problems of a results dict, one readable line each (empty: valid)."""
    if not isinstance(results, dict):
        return [f'results: expected a mapping, got {type(results).__name__}']
    problems = _check_mapping('results', results, TOP_SCHEMA, required=True)
    problems += _check_mapping('results', results, OPTIONAL_TOP_SCHEMA, required=False)
    attempts = results.get('attempts')
    if isinstance(attempts, list):
        if not attempts:
            problems.append('results.attempts: is empty')
        for i, attempt in enumerate(attempts):
            where = f'results.attempts[{i}]'
            if not isinstance(attempt, dict):
                problems.append(f'{where}: expected a mapping, got {type(attempt).__name__}')
                continue
            problems += _check_mapping(where, attempt, ATTEMPT_SCHEMA, required=True)
            problems += _check_mapping(where, attempt, OPTIONAL_ATTEMPT_SCHEMA, required=False)
            if attempt.get('attempt') != i + 1 and _is_kind(attempt.get('attempt'), 'int'):
                problems.append(f'{where}.attempt: expected {i + 1}, got {attempt["attempt"]}')
    if isinstance(results.get('global_hpf'), dict):
        problems += _check_mapping('results.global_hpf', results['global_hpf'], GLOBAL_SCHEMA,
                                   required=True)
    return problems


def is_number(value) -> bool:
    """Return whether a value is a finite real number (bools are not numbers here)."""
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def _is_kind(value, kind: str) -> bool:
    """Return whether a value has a schema kind."""
    if kind == 'number?':
        return value is None or is_number(value)
    if kind == 'number':
        return is_number(value)
    if kind == 'int':
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == 'points':
        return isinstance(value, list) and all(
            isinstance(p, (list, tuple)) and len(p) == 2 and all(is_number(c) for c in p)
            for p in value)
    return isinstance(value, {'str': str, 'bool': bool, 'list': list, 'dict': dict}[kind])


KIND_NAMES = {'str': 'a string', 'int': 'an integer', 'bool': 'true or false',
              'number': 'a finite number', 'number?': 'a finite number or null',
              'points': 'a list of [x, y] numbers', 'list': 'a list', 'dict': 'a mapping'}


def _check_mapping(where: str, mapping: dict, schema: dict, required: bool) -> list[str]:
    """Return the problems of the keys of ``schema`` in ``mapping``."""
    problems = []
    for key, kind in schema.items():
        if key not in mapping:
            if required:
                problems.append(f'{where}: missing key {key!r}')
            continue
        if not _is_kind(mapping[key], kind):
            shown = repr(mapping[key])
            shown = shown if len(shown) <= 40 else shown[:37] + '...'
            problems.append(f'{where}.{key}: expected {KIND_NAMES[kind]}, got {shown}')
    return problems
