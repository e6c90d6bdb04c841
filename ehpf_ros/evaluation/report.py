"""
The experiment's figure and table, as pure functions of its results dict (``results.json``).

:func:`format_table` prints the summary table, :func:`draw_report` draws the figure in the
spirit of the paper's Fig. 5-8; the dict's schema is :mod:`ehpf_ros.evaluation.results_schema`.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
import shapely
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, PathPatch
from matplotlib.path import Path as MplPath

from ehpf_ros.evaluation.results_schema import is_number
from ehpf_ros.evaluation.shortest_path import wall_shapes
from ehpf_ros.world.model import World

TABLE_COLUMNS = ('run', 'goal', 'collisions', 'length [m]', 'x shortest', 'min clear. [m]',
                 'local fields', 'route', 'sim [s]', 'wall [s]')
FIGURE_SIZE_IN = (17.0, 10.0)  # [in]
DPI = 110
FONT_SIZE = 11  # [pt]
MAX_REGION_OUTLINES = 80  # more scans than this: the union only, outlines would be a smudge
ATTEMPT_COLOURS = ('#1f77b4', '#2ca02c', '#9467bd', '#ff7f0e', '#8c564b', '#e377c2', '#17becf')
SHORTEST_COLOUR = '#d62728'
GLOBAL_COLOUR = '#111111'
WALL_COLOUR = '#3a3a3a'
INFLATED_COLOUR = '#d9d9d9'
SENSED_COLOUR = '#6baed6'
SEGMENT_COLOUR = '#e6550d'
CHANGING_COLOUR = '#ff8c00'  # doors, attempt walls and moving discs (RViz's 'changing' too)


def table_rows(results: dict) -> list[dict]:
    """
    Return the summary rows: one per attempt, then the global field and the shortest path.

    Each row maps the TABLE_COLUMNS to a value (None when unknown); 'x shortest' is the ratio
    of the row's length to the shortest path; the global field's 'wall [s]' is its solve time.
    In a changing world 'collisions' also gives the times a disc struck a robot that did not
    drive towards it.
    """
    shortest = results.get('shortest_path_m')

    def ratio(length):
        if not is_number(length) or not is_number(shortest) or shortest <= 0:
            return None
        return length / shortest

    rows = []
    for attempt in _attempts(results):
        length = attempt.get('path_length_m')
        rows.append({'run': f'attempt {attempt.get("attempt", len(rows) + 1)}',
                     'goal': attempt.get('reached_goal'),
                     'collisions': _collisions_text(attempt),
                     'length [m]': length, 'x shortest': ratio(length),
                     'min clear. [m]': attempt.get('min_clearance_m'),
                     'local fields': attempt.get('local_fields'),
                     'route': _route_text(attempt),
                     'sim [s]': attempt.get('sim_time_s'),
                     'wall [s]': attempt.get('wall_time_s')})
    hpf = results.get('global_hpf')
    if isinstance(hpf, dict):
        length = hpf.get('path_length_m')
        solve_ms = hpf.get('solve_ms')
        rows.append({'run': 'global HPF', 'goal': is_number(length) and length > 0,
                     'collisions': None, 'length [m]': length, 'x shortest': ratio(length),
                     'min clear. [m]': hpf.get('min_clearance_m'), 'local fields': None,
                     'route': None, 'sim [s]': None,
                     'wall [s]': solve_ms / 1000.0 if is_number(solve_ms) else None})
    rows.append({'run': 'shortest path', 'goal': is_number(shortest), 'collisions': None,
                 'length [m]': shortest, 'x shortest': ratio(shortest),
                 'min clear. [m]': None, 'local fields': None, 'route': None, 'sim [s]': None,
                 'wall [s]': None})
    return rows


def _collisions_text(attempt: dict):
    """Return an attempt's contact count, with the strikes of moving discs in a changing world."""
    contacts = attempt.get('collisions')
    if 'struck' not in attempt:
        return contacts
    return f'{_cell("collisions", contacts)} (struck {attempt["struck"]})'


def _route_text(attempt: dict) -> str | None:
    """Return what an attempt followed: explored, proven, or bets taken/given up."""
    kind = attempt.get('route_kind')
    if not isinstance(kind, str):
        return None
    bets, given_up = attempt.get('bets', 0), attempt.get('bets_abandoned', 0)
    return kind + (f' ({bets} bet{"s" * (bets != 1)}, {given_up} given up)' if bets else '')


def format_table(results: dict) -> str:
    """Return the summary table as aligned text for the terminal."""
    rows = [[_cell(column, row[column]) for column in TABLE_COLUMNS]
            for row in table_rows(results)]
    widths = [max(len(column), *(len(r[k]) for r in rows))
              for k, column in enumerate(TABLE_COLUMNS)]
    title = _title(results)

    def line(cells):
        first = cells[0].ljust(widths[0])
        return '  '.join([first] + [c.rjust(w) for c, w in zip(cells[1:], widths[1:])])
    rule = '-' * len(line(TABLE_COLUMNS))
    return '\n'.join([title, rule, line(TABLE_COLUMNS), rule] + [line(r) for r in rows] + [rule])


def draw_report(results: dict, world: World, out_png: str | Path) -> Path:
    """
    Draw the experiment's figure to ``out_png`` and return its path.

    Left, the map: walls with their thickness (and the region the robot centre cannot enter),
    rooms, start and goal, attempt 1's sensed regions, local segments and projected points,
    every attempt's driven path, the global field path and the shortest path. Right, one local
    field as a heat map with its streamline. Below, the table of lengths and ratios.
    """
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    # A bare Figure renders with Agg and leaves pyplot's global state (and any GUI) alone.
    style = {'font.size': FONT_SIZE, 'axes.titlesize': FONT_SIZE + 2,
             'legend.fontsize': FONT_SIZE - 1}
    with matplotlib.rc_context(style):
        figure = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI)
        grid = figure.add_gridspec(2, 3, width_ratios=(1.2, 0.5, 1.0), height_ratios=(3.2, 1.0),
                                   left=0.04, right=0.95, top=0.93, bottom=0.03,
                                   wspace=0.1, hspace=0.14)
        map_axes = figure.add_subplot(grid[0, 0])
        legend_axes = figure.add_subplot(grid[0, 1])
        field_axes = figure.add_subplot(grid[0, 2])
        table_axes = figure.add_subplot(grid[1, :])
        handles = _draw_map(map_axes, results, world)
        legend_axes.axis('off')
        legend_axes.legend(handles=handles, loc='center left', frameon=False,
                           borderaxespad=0.0, handlelength=2.2)
        _draw_local_field(field_axes, results.get('local_field_example'), world)
        _draw_table(table_axes, results)
        figure.suptitle(_title(results), fontsize=FONT_SIZE + 4, fontweight='bold')
        figure.savefig(out_png, dpi=DPI)
    return out_png


def _attempts(results: dict) -> list[dict]:
    """Return the attempt records that are mappings (an absent or broken list gives none)."""
    attempts = results.get('attempts')
    return [a for a in attempts if isinstance(a, dict)] if isinstance(attempts, list) else []


def _title(results: dict) -> str:
    """Return the one-line headline of a run."""
    parts = [f"world {results.get('world', '?')}", f"seed {results.get('seed', '?')}"]
    if results.get('mode'):
        parts.append(f"mode {results['mode']}")
    shortest = results.get('shortest_path_m')
    parts.append(f'shortest path {shortest:.2f} m' if is_number(shortest)
                 else 'no collision-free path')
    if is_number(results.get('straight_line_m')):
        parts.append(f"straight line {results['straight_line_m']:.2f} m")
    return ' | '.join(parts)


def _cell(column: str, value) -> str:
    """Return one table cell as text ('-' when unknown)."""
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'NO'
    if column == 'x shortest':
        return f'{value:.3f}'
    if isinstance(value, int):
        return str(value)
    if is_number(value):
        return f'{value:.2f}' if column != 'min clear. [m]' else f'{value:.3f}'
    return str(value)


def _points(value) -> np.ndarray:
    """Return a list of [x, y] as a (N, 2) float array; (0, 2) when absent or malformed."""
    try:
        array = np.asarray(value if value is not None else [], dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        return np.zeros((0, 2))
    return array[np.all(np.isfinite(array), axis=1)]


def _fill_shape(axes, shape, **style):
    """Fill a shapely (Multi)Polygon, holes left open, as one patch per polygon."""
    for polygon in getattr(shape, 'geoms', [shape]):
        if polygon.is_empty or polygon.geom_type != 'Polygon':
            continue
        rings = [np.asarray(polygon.exterior.coords)]
        rings += [np.asarray(hole.coords) for hole in polygon.interiors]
        vertices = np.vstack(rings)
        codes = np.concatenate([[MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2)
                                + [MplPath.CLOSEPOLY] for r in rings])
        axes.add_patch(PathPatch(MplPath(vertices, codes), **style))


def draw_walls(axes, world: World, with_inflation: bool):
    """Draw the walls with their widths, optionally the region the robot centre avoids."""
    shapes = wall_shapes(world.segments(include_bounds=True))
    half_widths = world.half_widths(include_bounds=True)
    if with_inflation:
        inflated = shapely.union_all(shapely.buffer(
            shapes, half_widths + world.robot_radius_m, quad_segs=6))
        _fill_shape(axes, shapely.intersection(inflated, shapely.box(*world.bounds)),
                    facecolor=INFLATED_COLOUR, edgecolor='none', zorder=1)
    walls = shapely.union_all(shapely.buffer(shapes, half_widths, quad_segs=6))
    _fill_shape(axes, walls, facecolor=WALL_COLOUR, edgecolor='none', zorder=2)


def _draw_changes(axes, world: World) -> list:
    """
    Draw what changes in a world and return its legend handles (none for a static world).

    Doors and attempt walls are outlined capsules, labelled with when they stand; a moving disc
    is drawn where it starts, with its loop dotted or its box dashed.
    """
    changes = world.changes
    half = world.wall_thickness_m / 2
    handles = []
    labelled = [(door.wall, 'door') for door in changes.doors]
    labelled += [(wall.wall, f'attempts {wall.from_attempt}..'
                  + ('' if wall.until_attempt is None else str(wall.until_attempt)))
                 for wall in changes.attempt_walls]
    for (x1, y1, x2, y2), label in labelled:
        capsule = shapely.buffer(shapely.LineString([(x1, y1), (x2, y2)]), half, quad_segs=6)
        _fill_shape(axes, capsule, facecolor='none', edgecolor=CHANGING_COLOUR, hatch='////',
                    linewidth=1.2, zorder=3)
        axes.text((x1 + x2) / 2, (y1 + y2) / 2, label, fontsize=FONT_SIZE - 2, ha='center',
                  va='bottom', color=CHANGING_COLOUR, zorder=8)
    if labelled:
        handles.append(Patch(facecolor='none', edgecolor=CHANGING_COLOUR, hatch='////',
                             label='doors and attempt walls'))
    for disc in changes.moving:
        x, y = disc.position(0.0)
        axes.add_patch(Circle((x, y), disc.radius_m, facecolor='none', edgecolor=CHANGING_COLOUR,
                              linewidth=1.6, zorder=3))
        if disc.loops:
            loop = np.vstack([disc.waypoints, disc.waypoints[:1]])
            axes.plot(*loop.T, color=CHANGING_COLOUR, ls=':', lw=1.2, zorder=3)
        else:
            x0, y0, x1, y1 = disc.box
            axes.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color=CHANGING_COLOUR,
                      ls='--', lw=0.8, zorder=3)
    if changes.moving:
        handles.append(Line2D([], [], marker='o', ls=':', color=CHANGING_COLOUR,
                              markerfacecolor='none', label='moving discs at t = 0, their ways'))
    return handles


def _draw_map(axes, results: dict, world: World) -> list:
    """Draw the map panel and return the legend handles."""
    handles = []
    draw_walls(axes, world, with_inflation=True)
    handles.append(Patch(facecolor=WALL_COLOUR, label='walls'))
    handles.append(Patch(facecolor=INFLATED_COLOUR, label='walls + robot radius'))
    handles += _draw_changes(axes, world)
    for room in world.rooms:
        x0, y0, x1, y1 = room.rect
        axes.text((x0 + x1) / 2, (y0 + y1) / 2, room.name.replace('_', ' '), ha='center',
                  va='center', fontsize=FONT_SIZE - 1, color='#777777', style='italic', zorder=3)
    attempts = _attempts(results)
    first = attempts[0] if attempts else {}

    regions = [_points(r) for r in first.get('sensed_regions') or []]
    regions = [r for r in regions if len(r) >= 3]
    if regions:
        union = shapely.union_all([shapely.make_valid(shapely.Polygon(r)) for r in regions])
        union = shapely.intersection(union, shapely.box(*world.bounds))
        _fill_shape(axes, union, facecolor=SENSED_COLOUR, alpha=0.18, edgecolor='none',
                    zorder=2.5)
        if len(regions) <= MAX_REGION_OUTLINES:
            axes.add_collection(PolyCollection(regions, facecolors='none',
                                               edgecolors=SENSED_COLOUR, linewidths=0.6,
                                               alpha=0.6, zorder=2.6))
        handles.append(Patch(facecolor=SENSED_COLOUR, alpha=0.35,
                             label=f'attempt 1 sensed ({len(regions)} scans)'))

    segments = [_points(s) for s in first.get('segments') or []]
    segments = [s for s in segments if len(s) >= 2]
    if segments:
        axes.add_collection(LineCollection(segments, colors=SEGMENT_COLOUR, linewidths=1.2,
                                           linestyles=':', zorder=4))
        handles.append(Line2D([], [], color=SEGMENT_COLOUR, ls=':', lw=1.5,
                              label=f'attempt 1 local segments ({len(segments)})'))

    shortest = _points(results.get('shortest_path'))
    if len(shortest) >= 2:
        axes.plot(*shortest.T, color=SHORTEST_COLOUR, ls='--', lw=2.0, zorder=5)
        handles.append(Line2D([], [], color=SHORTEST_COLOUR, ls='--', lw=2.0,
                              label=_length_label('shortest path',
                                                  results.get('shortest_path_m'))))
    hpf = results.get('global_hpf') if isinstance(results.get('global_hpf'), dict) else {}
    hpf_path = _points(hpf.get('path'))
    if len(hpf_path) >= 2:
        axes.plot(*hpf_path.T, color=GLOBAL_COLOUR, ls='-.', lw=1.8, zorder=5)
        handles.append(Line2D([], [], color=GLOBAL_COLOUR, ls='-.', lw=1.8,
                              label=_length_label('global HPF', hpf.get('path_length_m'))))

    routes_drawn = False
    for k, attempt in enumerate(attempts):
        colour = ATTEMPT_COLOURS[k % len(ATTEMPT_COLOURS)]
        route = _points(attempt.get('route'))
        if len(route) >= 2:
            axes.plot(*route.T, color=colour, lw=1.0, ls=(0, (1, 2)), alpha=0.8, zorder=5.5)
            routes_drawn = True
        path = _points(attempt.get('path'))
        if len(path) >= 2:
            axes.plot(*path.T, color=colour, lw=2.4 if k == 0 else 2.0, alpha=0.9, zorder=6)
        reached = '' if attempt.get('reached_goal', True) else ', goal NOT reached'
        handles.append(Line2D([], [], color=colour, lw=2.2, label=_length_label(
            f'attempt {attempt.get("attempt", k + 1)} driven', attempt.get('path_length_m'))
            + reached))
    if routes_drawn:
        handles.append(Line2D([], [], color='#555555', lw=1.0, ls=(0, (1, 2)),
                              label='evolved routes (dotted)'))
    given_up = [(_points(a.get('bets_abandoned_at')), ATTEMPT_COLOURS[k % len(ATTEMPT_COLOURS)])
                for k, a in enumerate(attempts)]
    for points, colour in given_up:
        if len(points):
            axes.scatter(*points.T, marker='X', s=110, color=colour, edgecolor='black',
                         linewidths=1.0, zorder=8)
    count = sum(len(points) for points, _ in given_up)
    if count:
        handles.append(Line2D([], [], marker='X', ls='none', color='#777777', markersize=10,
                              markeredgecolor='black',
                              label=f'bet on unseen space given up ({count})'))
    handles += _draw_events(axes, attempts)
    projected = _points(first.get('projected_points'))
    if len(projected):
        axes.scatter(*projected.T, marker='D', s=34, facecolor='white', edgecolor=SEGMENT_COLOUR,
                     linewidths=1.6, zorder=7)
        handles.append(Line2D([], [], marker='D', ls='none', markerfacecolor='white',
                              markeredgecolor=SEGMENT_COLOUR, markeredgewidth=1.6,
                              label=f'attempt 1 projected points ({len(projected)})'))

    draw_start_goal(axes, world)
    handles += [Line2D([], [], marker='o', ls='none', color='#2ca02c', markersize=9,
                       markeredgecolor='black', label='start'),
                Line2D([], [], marker='*', ls='none', color='gold', markersize=15,
                       markeredgecolor='black', label='goal')]
    frame_axes(axes, world.bounds, margin=0.25)
    axes.set_title('map: walls, sensing, local segments and paths')
    return handles


# Where an attempt stopped for something in its way, and where it replanned its route.
EVENT_MARKERS = (('waited_at', 'o', 'waited for a return in the way'),
                 ('replanned_at', '^', 'route replanned'))


def _draw_events(axes, attempts: list[dict]) -> list:
    """Mark each attempt's waits and replans in its colour; return their legend handles."""
    handles = []
    for key, marker, text in EVENT_MARKERS:
        count = 0
        for k, attempt in enumerate(attempts):
            points = _points(attempt.get(key))
            if len(points):
                axes.scatter(*points.T, marker=marker, s=60,
                             color=ATTEMPT_COLOURS[k % len(ATTEMPT_COLOURS)],
                             edgecolor='black', linewidths=0.8, zorder=8)
                count += len(points)
        if count:
            handles.append(Line2D([], [], marker=marker, ls='none', color='#777777',
                                  markersize=8, markeredgecolor='black',
                                  label=f'{text} ({count})'))
    return handles


def draw_start_goal(axes, world: World):
    """Draw the start pose (disk of the robot's size with a heading arrow) and the goal."""
    x, y, yaw = world.start
    axes.add_patch(Circle((x, y), world.robot_radius_m, facecolor='#2ca02c', edgecolor='black',
                          zorder=8))
    arrow = 2.5 * world.robot_radius_m
    axes.annotate('', xy=(x + arrow * math.cos(yaw), y + arrow * math.sin(yaw)), xytext=(x, y),
                  arrowprops={'arrowstyle': '->', 'lw': 1.8, 'color': 'black'}, zorder=9)
    axes.plot(*world.goal, marker='*', color='gold', markersize=20, markeredgecolor='black',
              zorder=9)


def _length_label(name: str, length) -> str:
    """Return a legend label with a length when known."""
    return f'{name} ({length:.2f} m)' if is_number(length) else name


def frame_axes(axes, bounds, margin: float):
    """Set equal aspect, limits a margin beyond ``bounds`` and labelled axes in metres."""
    x0, y0, x1, y1 = bounds
    axes.set_xlim(x0 - margin, x1 + margin)
    axes.set_ylim(y0 - margin, y1 + margin)
    axes.set_aspect('equal')
    axes.set_xlabel('x [m]')
    axes.set_ylabel('y [m]')
    axes.grid(True, color='#eeeeee', lw=0.6, zorder=0)
    axes.set_axisbelow(True)


def _draw_local_field(axes, example, world: World):
    """Draw one local field as a heat map with its streamline and the nearby obstacles."""
    if not isinstance(example, dict) or example.get('potential') is None:
        axes.text(0.5, 0.5, 'no local field recorded', ha='center', va='center',
                  transform=axes.transAxes, fontsize=FONT_SIZE + 1, color='#777777')
        axes.set_axis_off()
        return
    potential = np.array([[np.nan if v is None else v for v in row]
                          for row in example['potential']], dtype=float)
    resolution = float(example.get('resolution', 0.05))
    ox, oy = (float(v) for v in example.get('origin', (0.0, 0.0)))
    rows, cols = potential.shape
    extent = (ox, ox + cols * resolution, oy, oy + rows * resolution)
    cmap = matplotlib.colormaps['viridis'].with_extremes(bad='#f2f2f2')
    image = axes.imshow(np.ma.masked_invalid(potential), origin='lower', extent=extent,
                        cmap=cmap, interpolation='nearest', zorder=1)
    if np.isfinite(potential).sum() > 4 and np.nanmax(potential) > np.nanmin(potential):
        centres_x = ox + (np.arange(cols) + 0.5) * resolution
        centres_y = oy + (np.arange(rows) + 0.5) * resolution
        axes.contour(centres_x, centres_y, np.ma.masked_invalid(potential), levels=12,
                     colors='white', linewidths=0.5, alpha=0.6, zorder=2)
    axes.figure.colorbar(image, ax=axes, fraction=0.046, pad=0.03, label='potential V')
    draw_walls(axes, world, with_inflation=False)
    obstacles = _points(example.get('obstacles'))
    if len(obstacles):
        axes.scatter(*obstacles.T, s=6, color='#d62728', zorder=4, label='sensed obstacle')
    streamline = _points(example.get('streamline'))
    if len(streamline) >= 2:
        axes.plot(*streamline.T, color='white', lw=3.6, zorder=5)
        axes.plot(*streamline.T, color=SEGMENT_COLOUR, lw=2.0, zorder=6, label='streamline')
    robot = _points(example.get('robot'))
    if len(robot):
        axes.add_patch(Circle(robot[0], world.robot_radius_m, facecolor='#2ca02c',
                              edgecolor='black', zorder=7))
        axes.plot([], [], marker='o', ls='none', color='#2ca02c', markeredgecolor='black',
                  label='robot (V = 1)')
    target = _points(example.get('projected_point'))
    if len(target):
        axes.scatter(*target.T, marker='D', s=70, facecolor='white', edgecolor=SEGMENT_COLOUR,
                     linewidths=2.0, zorder=8, label='projected point q_p (V = 0)')
    # The local grid may reach past the world's outer walls; nothing is out there to show.
    margin = 2 * world.wall_thickness_m
    bx0, by0, bx1, by1 = world.bounds
    axes.set_xlim(max(extent[0], bx0 - margin), min(extent[1], bx1 + margin))
    axes.set_ylim(max(extent[2], by0 - margin), min(extent[3], by1 + margin))
    axes.set_aspect('equal')
    axes.set_xlabel('x [m]')
    axes.set_ylabel('y [m]')
    axes.legend(loc='upper center', bbox_to_anchor=(0.5, -0.09), ncol=2, frameon=False)
    axes.set_title('one local harmonic field (grey: not sensed / obstacle)')


def _draw_table(axes, results: dict):
    """Draw the summary table, each attempt's run label in its path colour."""
    axes.axis('off')
    rows = table_rows(results)
    cells = [[_cell(column, row[column]) for column in TABLE_COLUMNS] for row in rows]
    # Each column as wide as its longest text (a route with bets reads longer than a number).
    chars = [max(len(column), *(len(row[k]) for row in cells)) + 3
             for k, column in enumerate(TABLE_COLUMNS)]
    table = axes.table(cellText=cells, colLabels=TABLE_COLUMNS, loc='center', cellLoc='center',
                       colWidths=[c / sum(chars) for c in chars])
    table.auto_set_font_size(False)
    table.set_fontsize(FONT_SIZE)
    table.scale(1.0, 1.45)
    for (r, c), cell in table.get_celld().items():
        cell.set_edgecolor('#bbbbbb')
        if r == 0:
            cell.set_text_props(fontweight='bold')
            cell.set_facecolor('#eeeeee')
        elif c == 0 and r - 1 < len(_attempts(results)):
            cell.get_text().set_color(ATTEMPT_COLOURS[(r - 1) % len(ATTEMPT_COLOURS)])
            cell.get_text().set_fontweight('bold')
        if r > 0 and cells[r - 1][1] == 'NO' and c == 1:
            cell.get_text().set_color('#d62728')
