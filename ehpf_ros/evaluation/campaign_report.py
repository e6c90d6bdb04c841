"""
What a campaign shows: one row per run and attempt, its CSV, its figure and its progress line.

A row holds the run (world, family, mode, seed, attempts, state: done or failed), the attempt
(number, goal reached, how it ended, driven length, ratio to the exact shortest path for the
disk when it reached the goal, backslide and over budget as
:mod:`ehpf_ros.evaluation.run_figures` judges them, collisions, strikes by moving discs,
clearance, local fields, simulated and wall time) and the run's wall time and failure
message. Every column but the TIMING_FIELDS is a pure function of world, mode, seed and
attempts.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
import time

import matplotlib
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
import numpy as np

from ehpf_ros.evaluation.run_figures import BACKSLIDE_TOLERANCE, summarise

ROW_FIELDS = ('world', 'family', 'mode', 'seed', 'attempts', 'attempt', 'state', 'reached',
              'end', 'length_m', 'shortest_m', 'ratio', 'ratio_hpf', 'backslide', 'over_budget',
              'collisions', 'struck', 'min_clearance_m', 'local_fields', 'sim_time_s',
              'wall_time_s', 'run_wall_s', 'message')
TIMING_FIELDS = ('wall_time_s', 'run_wall_s')  # [s] of the machine, not of the run
NOT_RUN = 'did not run'
PROGRESS_WIDTH = 100  # characters the progress line is padded to
FIGURE_SIZE_IN = (15.0, 10.0)
FIGURE_DPI = 110
SUCCESS_COLOURS = 'RdYlGn'
WALL_BINS = 20


def attempt_rows(task, results: dict | None, state: str, message: str,
                 budget: float) -> list[dict]:
    """Return the rows of one run (a Task), one per planned attempt; no results: NaN figures."""
    figures = summarise(results or {}, task.attempts, task.mode, budget)
    by_number = {a['attempt']: a for a in (results or {}).get('attempts', [])}
    rows = []
    for k in range(1, task.attempts + 1):
        attempt = by_number.get(k, {})
        rows.append({
            'world': task.world, 'family': task.family, 'mode': task.mode, 'seed': task.seed,
            'attempts': task.attempts, 'attempt': k, 'state': state,
            'reached': figures[f'reached{k}'], 'end': attempt.get('end', NOT_RUN),
            'length_m': attempt.get('path_length_m', math.nan),
            'shortest_m': figures['shortest_m'] if figures['shortest_m'] else math.nan,
            'ratio': figures[f'ratio{k}'], 'ratio_hpf': figures['ratio_hpf'],
            'backslide': figures[f'backslide{k}'], 'over_budget': figures[f'over_budget{k}'],
            'collisions': attempt.get('collisions', 0),
            'struck': attempt.get('struck', 0),  # a disc ran into it, not it into the disc
            'min_clearance_m': attempt.get('min_clearance_m', math.nan),
            'local_fields': attempt.get('local_fields', 0),
            'sim_time_s': attempt.get('sim_time_s', math.nan),
            'wall_time_s': attempt.get('wall_time_s', math.nan),
            'run_wall_s': (results or {}).get('wall_time_s', math.nan),
            'message': message.replace('\n', '; ')})
    return rows


def without_timing(rows: list[dict]) -> list[dict]:
    """Return the rows without the machine's times: what equal seeds must reproduce."""
    return [{k: v for k, v in row.items() if k not in TIMING_FIELDS} for row in rows]


def write_table(rows: list[dict], path: Path) -> Path:
    """Write the rows as CSV in campaign order, floats in full precision (diffable)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=ROW_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    return path


class Progress:
    """One line on a stream, redrawn in place: runs finished of all, failures, time left."""

    def __init__(self, total: int, finished: int, failed: int, stream):
        self.total, self.finished, self.failed = total, finished, failed
        self.stream = stream
        self.ran = 0  # runs finished in this pass, the pace of the estimate
        self.started_s = time.monotonic()
        self.in_place = bool(getattr(stream, 'isatty', lambda: False)())
        self.draw()

    def update(self, failed: bool):
        """Count a finished run and redraw."""
        self.ran += 1
        self.finished += 1
        self.failed += bool(failed)
        self.draw()

    def line(self) -> str:
        """Return the progress line."""
        left = self.total - self.finished
        if not left:
            eta = 'done'
        elif self.ran:
            eta = 'ETA ' + clock((time.monotonic() - self.started_s) / self.ran * left)
        else:
            eta = 'ETA ?'
        share = self.finished / self.total if self.total else 1.0
        bar = '#' * round(20 * share)
        return (f'campaign [{bar:<20}] {self.finished}/{self.total} runs, '
                f'{self.failed} failed, {eta}')

    def draw(self):
        """Write the line: in place on a terminal, as a new line elsewhere (a log)."""
        if self.in_place:
            self.stream.write('\r' + self.line().ljust(PROGRESS_WIDTH))
        else:
            self.stream.write(self.line() + '\n')
        self.stream.flush()

    def close(self):
        """End the line on a terminal."""
        if self.in_place:
            self.stream.write('\n')
            self.stream.flush()


def clock(seconds: float) -> str:
    """Return a duration as H:MM:SS."""
    seconds = int(round(seconds))
    return f'{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}'


def _ordered(values) -> list:
    """Return the distinct values in order of first appearance."""
    return list(dict.fromkeys(values))


def draw_campaign(rows: list[dict], path: Path) -> Path:
    """Draw the campaign's figure: success, ratios, backslides, wall time per run."""
    path = Path(path)
    with matplotlib.rc_context({'font.size': 9}):
        figure = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI, layout='constrained')
        (success, ratios), (backslides, walls) = figure.subplots(2, 2)
        _draw_success(success, rows)
        _draw_ratios(ratios, rows)
        _draw_backslides(backslides, rows)
        _draw_wall_times(walls, rows)
        runs = {(r['world'], r['mode'], r['seed']): r for r in rows}
        failed = sum(r['state'] == 'failed' for r in runs.values())
        figure.suptitle(f'campaign: {len(runs)} runs ({failed} failed), '
                        f'{len(_ordered(r["world"] for r in rows))} worlds, '
                        f'modes {", ".join(_ordered(r["mode"] for r in rows))}, '
                        f'seeds {", ".join(str(s) for s in _ordered(r["seed"] for r in rows))}')
        figure.savefig(path)
    return path


def _draw_success(axes, rows):
    """Heat map: the fraction of runs reaching the goal, per family (rows) and mode x attempt."""
    families = _ordered(r['family'] for r in rows) + ['all']
    columns = _ordered((r['mode'], r['attempt']) for r in rows)
    table = np.full((len(families), len(columns)), np.nan)
    for i, family in enumerate(families):
        for j, (mode, attempt) in enumerate(columns):
            cell = [r['reached'] for r in rows if r['mode'] == mode and r['attempt'] == attempt
                    and family in ('all', r['family'])]
            if cell:
                table[i, j] = sum(cell) / len(cell)
                axes.text(j, i, f'{table[i, j]:.2f}\n{sum(cell)}/{len(cell)}', ha='center',
                          va='center', fontsize=8)
    image = axes.imshow(table, cmap=SUCCESS_COLOURS, vmin=0.0, vmax=1.0, aspect='auto')
    axes.figure.colorbar(image, ax=axes, label='success (fraction of runs)')
    axes.set_xticks(range(len(columns)), [f'{m}\nattempt {k}' for m, k in columns])
    axes.set_yticks(range(len(families)), families)
    axes.set_title('success per attempt and family')


def _draw_ratios(axes, rows):
    """Box plots of the ratio to the shortest path, per mode and attempt (goal reached)."""
    columns = _ordered((r['mode'], r['attempt']) for r in rows)
    data = [[r['ratio'] for r in rows if (r['mode'], r['attempt']) == c
             and math.isfinite(r['ratio'])] for c in columns]
    shown = [i for i, d in enumerate(data) if d]
    if shown:
        axes.boxplot([data[i] for i in shown], positions=shown, widths=0.6)
        spread = np.random.default_rng(0)  # the jitter of the dots only, the same every time
        for i in shown:
            axes.plot(i + spread.uniform(-0.15, 0.15, len(data[i])), data[i], '.', alpha=0.4,
                      color='tab:blue')
    axes.axhline(1.0, color='grey', lw=0.8, ls='--')
    axes.set_xticks(range(len(columns)),
                    [f'{m}\nattempt {k}\n{len(d)} reached' for (m, k), d in zip(columns, data)])
    axes.set_xlim(-0.5, len(columns) - 0.5)
    axes.set_ylabel('driven length / shortest path for the disk')
    axes.set_title('ratio to the shortest path (attempts that reached the goal)')


def _draw_backslides(axes, rows):
    """Bars: the fraction of runs with a backslide, per family and mode."""
    families = _ordered(r['family'] for r in rows)
    modes = _ordered(r['mode'] for r in rows)
    width = 0.8 / len(modes)
    for m, mode in enumerate(modes):
        shares, labels = [], []
        for family in families:
            runs = {}
            for r in rows:
                if r['mode'] == mode and r['family'] == family:
                    key = (r['world'], r['seed'])
                    runs[key] = runs.get(key, False) or bool(r['backslide'])
            shares.append(sum(runs.values()) / len(runs) if runs else 0.0)
            labels.append(f'{sum(runs.values())}/{len(runs)}')
        x = np.arange(len(families)) + (m - (len(modes) - 1) / 2) * width
        bars = axes.bar(x, shares, width, label=mode)
        axes.bar_label(bars, labels, fontsize=8)
    axes.set_xticks(range(len(families)), families)
    axes.set_ylim(0.0, 1.1)
    axes.set_ylabel('runs with a backslide (fraction)')
    axes.set_title('backslides: a later attempt failing, or driving more than '
                   f'{BACKSLIDE_TOLERANCE:g} x the best before')
    axes.legend()


def _draw_wall_times(axes, rows):
    """Histogram of the wall time per run, one per mode."""
    runs = {(r['world'], r['mode'], r['seed']): r for r in rows}
    modes = _ordered(r['mode'] for r in rows)
    times = {m: [r['run_wall_s'] for r in runs.values() if r['mode'] == m
                 and math.isfinite(r['run_wall_s'])] for m in modes}
    finite = [t for ts in times.values() for t in ts]
    if finite:
        bins = np.linspace(0.0, max(finite) * 1.05, WALL_BINS + 1)
        for mode in modes:
            if times[mode]:
                axes.hist(times[mode], bins=bins, alpha=0.6,
                          label=f'{mode}: median {np.median(times[mode]):.1f} s, '
                                f'total {sum(times[mode]):.0f} s')
        axes.legend()
    axes.set_xlabel('wall time of a run [s]')
    axes.set_ylabel('runs')
    axes.yaxis.set_major_locator(MaxNLocator(integer=True))
    axes.set_title('wall time per run (all its attempts)')
