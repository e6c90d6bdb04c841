"""The report: a results dict from a real two_walls world renders, tabulates and validates."""

import copy
import math

import numpy as np
import pytest
import shapely

from ehpf_ros.evaluation.report import draw_report, format_table, table_rows
from ehpf_ros.evaluation.results_schema import validate_results
from ehpf_ros.evaluation.shortest_path import min_clearance, shortest_path
from ehpf_ros.world.model import load_world, path_length

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
STEP_M = 0.1  # [m] spacing of the recorded poses (the issue asks for >= 10 per metre)
SCAN_SPACING_M = 1.5  # [m] between the synthetic scans, one per local field


def densify(path, step=STEP_M):
    """Return points along a polyline no farther apart than ``step``."""
    pieces = [np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1))[:-1]
              for a, b in zip(path[:-1], path[1:])]
    return np.vstack(pieces + [path[-1:]])


def sensed_region(world, pose_xy, beams=72):
    """Return a scan's sensed polygon by casting beams against the thick walls (shapely)."""
    walls = shapely.union_all(shapely.buffer(shapely.linestrings(
        world.segments().reshape(-1, 2, 2)), world.wall_thickness_m / 2))
    origin = shapely.Point(pose_xy)
    ends = []
    for angle in np.linspace(0.0, 2 * math.pi, beams, endpoint=False):
        end = pose_xy + world.sensor.range_m * np.array([math.cos(angle), math.sin(angle)])
        hit = shapely.LineString([pose_xy, end]).intersection(walls)
        distance = world.sensor.range_m if hit.is_empty else origin.distance(hit)
        ends.append(pose_xy + distance * (end - pose_xy) / world.sensor.range_m)
    return np.array(ends)


def local_field_example(world, robot, target):
    """Return a stand-in local field: a smooth potential inside the sensed disk, 1 to 0."""
    resolution = 0.05
    origin = robot - world.sensor.range_m
    cells = int(round(2 * world.sensor.range_m / resolution))
    xs = origin[0] + (np.arange(cells) + 0.5) * resolution
    ys = origin[1] + (np.arange(cells) + 0.5) * resolution
    x, y = np.meshgrid(xs, ys)
    points = np.column_stack([x.ravel(), y.ravel()])
    near_target = np.linalg.norm(points - target, axis=1)
    potential = np.clip(near_target / np.linalg.norm(robot - target), 0.0, 1.0)
    outside = ((np.linalg.norm(points - robot, axis=1) > world.sensor.range_m)
               | (world.clearance(points) < world.robot_radius_m))
    potential[outside] = np.nan
    grid = [[None if np.isnan(v) else float(v) for v in row]
            for row in potential.reshape(cells, cells)]
    return {'origin': origin.tolist(), 'resolution': resolution, 'potential': grid,
            'streamline': np.linspace(robot, target, 20).tolist(), 'robot': robot.tolist(),
            'projected_point': target.tolist()}


def attempt_record(world, number, path, with_detail):
    """Return one attempt's record, its measures computed the single way."""
    poses = densify(path)
    record = {'attempt': number, 'reached_goal': True, 'collisions': 0,
              'path_length_m': path_length(poses), 'min_clearance_m': min_clearance(world, poses),
              'local_fields': 0, 'projected_points': [], 'path': poses.tolist(),
              'sim_time_s': path_length(poses) / 0.4, 'wall_time_s': 2.0 + number}
    if with_detail:
        marks = poses[::int(SCAN_SPACING_M / STEP_M)]
        record['projected_points'] = marks[1:].tolist()
        record['local_fields'] = len(marks) - 1
        cut = int(SCAN_SPACING_M / STEP_M)
        record['segments'] = [poses[k:k + cut + 1].tolist() for k in range(0, len(poses) - 1, cut)]
        record['sensed_regions'] = [sensed_region(world, m).tolist() for m in marks]
    else:
        record['route'] = path.tolist()
    return record


@pytest.fixture(scope='module')
def world():
    """Return the paper's first scenario."""
    return load_world('two_walls')


@pytest.fixture(scope='module')
def results(world):
    """Return a results dict as the experiment writes it."""
    return make_results(world)


def make_results(world):
    """Return a results dict for a world, its paths shortest paths with spare clearance."""
    shortest = shortest_path(world)
    attempts = [attempt_record(world, k + 1, shortest_path(world, extra).path, k == 0)
                for k, extra in enumerate((0.11, 0.06, 0.02))]
    hpf = densify(shortest_path(world, 0.08).path)
    first = np.array(attempts[0]['path'])
    return {'world': world.name, 'seed': 0, 'mode': 'explore',
            'shortest_path_m': shortest.length_m, 'shortest_path': shortest.path.tolist(),
            'straight_line_m': math.dist(world.start[:2], world.goal),
            'attempts': attempts,
            'global_hpf': {'path_length_m': path_length(hpf),
                           'min_clearance_m': min_clearance(world, hpf), 'solve_ms': 80.0,
                           'path': hpf.tolist()},
            'local_field_example': local_field_example(world, first[15], first[30])}


def test_valid_results_have_no_problems(results):
    """The synthetic record follows the schema."""
    assert validate_results(results) == []


def test_validate_catches_missing_keys_and_wrong_types(results):
    """A missing key, a wrong type, a bool for an int and a malformed path are each reported."""
    broken = copy.deepcopy(results)
    del broken['shortest_path_m']
    del broken['attempts'][1]['min_clearance_m']
    broken['attempts'][0]['path_length_m'] = '13.9'
    broken['attempts'][0]['collisions'] = False
    broken['attempts'][2]['path'] = [[1.0, 2.0], [3.0]]
    broken['global_hpf']['solve_ms'] = None
    problems = validate_results(broken)
    assert len(problems) == 6, problems
    joined = '\n'.join(problems)
    assert "results: missing key 'shortest_path_m'" in joined
    assert "results.attempts[1]: missing key 'min_clearance_m'" in joined
    assert "results.attempts[0].path_length_m: expected a finite number, got '13.9'" in joined
    assert 'results.attempts[0].collisions: expected an integer' in joined
    assert 'results.attempts[2].path: expected a list of [x, y]' in joined
    assert 'results.global_hpf.solve_ms' in joined
    assert validate_results([]) == ['results: expected a mapping, got list']
    misnumbered = copy.deepcopy(results)
    misnumbered['attempts'][1]['attempt'] = 7
    assert validate_results(misnumbered) == ['results.attempts[1].attempt: expected 2, got 7']


def test_unreachable_goal_may_have_null_lengths(results):
    """A run without a path: shortest_path_m and the global lengths may be null, nothing else."""
    failed = copy.deepcopy(results)
    failed['shortest_path_m'] = None
    failed['global_hpf'].update(path_length_m=None, min_clearance_m=None, path=[])
    failed['attempts'][0]['reached_goal'] = False
    assert validate_results(failed) == []
    rows = table_rows(failed)
    assert all(row['x shortest'] is None for row in rows)
    assert '\n'.join(format_table(failed).splitlines()[3:]).count(' NO ') >= 1


def test_table_has_one_row_per_attempt_with_ratios_to_the_shortest_path(results):
    """Rows: the attempts, the global field, the shortest path; ratios are length / shortest."""
    rows = table_rows(results)
    shortest = results['shortest_path_m']
    assert [row['run'] for row in rows] == ['attempt 1', 'attempt 2', 'attempt 3', 'global HPF',
                                            'shortest path']
    for row, attempt in zip(rows, results['attempts']):
        assert row['x shortest'] == pytest.approx(attempt['path_length_m'] / shortest)
    assert rows[3]['x shortest'] == pytest.approx(
        results['global_hpf']['path_length_m'] / shortest)
    assert rows[4]['x shortest'] == 1.0
    # The paths kept 0.11, 0.06 and 0.02 m spare: longer with more clearance, all above 1.
    ratios = [row['x shortest'] for row in rows[:3]]
    assert ratios[0] > ratios[1] > ratios[2] > 1.0
    text = format_table(results)
    lines = text.splitlines()
    assert sum(line.startswith('attempt ') for line in lines) == 3
    attempt_2 = next(line for line in lines if line.startswith('attempt 2'))
    assert f'{ratios[1]:.3f}' in attempt_2.split()
    assert f"{results['attempts'][1]['path_length_m']:.2f}" in attempt_2.split()
    assert 'shortest path' in lines[0] and f'{shortest:.2f} m' in lines[0]


def test_report_png_has_a_sane_size(results, world, tmp_path):
    """The figure renders to a PNG of the planned pixel size and a plausible file size."""
    out = draw_report(results, world, tmp_path / 'out' / 'report.png')
    data = out.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    width, height = int.from_bytes(data[16:20], 'big'), int.from_bytes(data[20:24], 'big')
    assert (width, height) == (1870, 1100)
    assert 50_000 < len(data) < 3_000_000


def test_report_survives_missing_optional_keys(results, world, tmp_path):
    """Only the required keys: the figure still renders, with an empty field panel."""
    bare = {key: copy.deepcopy(results[key])
            for key in ('world', 'seed', 'shortest_path_m', 'attempts', 'global_hpf')}
    for attempt in bare['attempts']:
        for key in ('segments', 'sensed_regions', 'route'):
            attempt.pop(key, None)
    out = draw_report(bare, world, tmp_path / 'bare.png')
    assert out.stat().st_size > 20_000
    assert validate_results(bare) == []


def test_house_report_labels_rooms(world, tmp_path):
    """The house (a 180 degree sensor, rooms) renders with the shortest path alone."""
    house = load_world('house')
    shortest = shortest_path(house)
    record = {'world': 'house', 'seed': 0, 'shortest_path_m': shortest.length_m,
              'shortest_path': shortest.path.tolist(),
              'attempts': [attempt_record(house, 1, shortest_path(house, 0.1).path, True)],
              'global_hpf': {'path_length_m': None, 'min_clearance_m': None, 'solve_ms': 5.0,
                             'path': []}}
    assert validate_results(record) == []
    out = draw_report(record, house, tmp_path / 'house.png')
    assert out.stat().st_size > 20_000


def test_a_changing_world_draws_what_changes_and_counts_strikes_apart(results, world, tmp_path):
    """Doors, attempt walls and discs get legend entries and patches; the table gives strikes."""
    from matplotlib.figure import Figure
    from ehpf_ros.evaluation.report import _draw_changes
    from ehpf_ros.evaluation.worldgen import world_to_dict
    from ehpf_ros.world.model import parse_world
    data = world_to_dict(world)
    data['doors'] = [{'wall': [4.0, 0.0, 4.0, 2.5], 'period': 30.0, 'open': 15.0}]
    data['attempt_walls'] = [{'wall': [1.0, 5.0, 4.0, 5.0], 'from_attempt': 2}]
    data['moving'] = [{'radius': 0.25, 'speed': 0.3, 'waypoints': [[3.0, 6.5], [6.5, 3.0]]}]
    changing = parse_world(data)
    axes = Figure().add_subplot()
    labels = [handle.get_label() for handle in _draw_changes(axes, changing)]
    assert labels == ['doors and attempt walls', 'moving discs at t = 0, their ways']
    assert len(axes.patches) == 3  # two capsules and the disc
    assert _draw_changes(Figure().add_subplot(), world) == []
    struck = copy.deepcopy(results)
    struck['attempts'][0]['struck'] = 1
    assert '0 (struck 1)' in format_table(struck).splitlines()[4]
    assert draw_report(struck, changing, tmp_path / 'changing.png').stat().st_size > 50_000


def test_waits_and_replans_are_marked_and_counted_in_the_legend(results):
    """Each attempt's waits and replans: a marker each, one legend entry per kind with counts."""
    from matplotlib.figure import Figure
    from ehpf_ros.evaluation.report import _draw_events
    marked = copy.deepcopy(results)
    marked['attempts'][0]['waited_at'] = [[1.0, 1.0], [2.0, 2.0]]
    marked['attempts'][-1]['replanned_at'] = [[3.0, 3.0]]
    assert validate_results(marked) == []
    axes = Figure().add_subplot()
    labels = [handle.get_label() for handle in _draw_events(axes, marked['attempts'])]
    assert labels == ['waited for a return in the way (2)', 'route replanned (1)']
    assert sum(len(c.get_offsets()) for c in axes.collections) == 3
    assert _draw_events(Figure().add_subplot(), results['attempts']) == []
    marked['attempts'][0]['waited_at'] = 'here'
    assert validate_results(marked)
