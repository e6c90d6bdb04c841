"""
Benchmark of the harmonic field solver against red-black SOR.

Run as ``python bench/field_bench.py``. On open and cluttered square grids of 40, 80, 160 and
320 cells a side it times ``field.solve_field`` (median of several runs) and a vectorised
red-black SOR (over-relaxation tuned on the grid size) to the same residual tolerance, then the
global two_walls field at 0.05 m. SOR runs are capped in time; a capped run is marked and its
time is a lower bound. The last line is machine-readable.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.field.global_field import plan_global  # noqa: E402
from ehpf_ros.field.harmonic import ObstacleCondition, solve_field  # noqa: E402
from ehpf_ros.world.grid import Grid  # noqa: E402
from ehpf_ros.world.model import load_world  # noqa: E402

SIZES = (40, 80, 160, 320)  # [cells a side]
RESOLUTION = 0.05  # [m/cell]
TOLERANCE = 1e-9  # max residual of the discrete equations, both solvers
DIRECT_RUNS = 9  # runs per grid for the median
SOR_SECONDS = 12.0  # cap on one SOR run [s]
SEED = 3


def bench_grid(n: int, cluttered: bool, seed: int = SEED):
    """Return (free, sources, sinks): source near one corner, sink near the other."""
    rng = np.random.default_rng(seed + n)
    free = np.ones((n, n), dtype=bool)
    if cluttered:  # random rectangles covering roughly a fifth of the grid
        for _ in range(n // 3):
            r, c = rng.integers(0, n, 2)
            h, w = rng.integers(1, max(2, n // 8), 2)
            free[r:r + h, c:c + w] = False
    sources = np.zeros_like(free)
    sinks = np.zeros_like(free)
    margin = max(1, n // 10)
    sources[margin, margin] = True
    sinks[n - 1 - margin, n - 1 - margin] = True
    free[margin - 1:margin + 2, margin - 1:margin + 2] = True
    free[n - 2 - margin:n + 1 - margin, n - 2 - margin:n + 1 - margin] = True
    return free, sources, sinks


def _neighbour_sum(values: np.ndarray, mask: np.ndarray):
    """Return the sum of 4-neighbour values and the count of 4-neighbours inside ``mask``."""
    total = np.zeros_like(values)
    count = np.zeros_like(values)
    v = np.where(mask, values, 0.0)
    m = mask.astype(float)
    total[:, :-1] += v[:, 1:]
    total[:, 1:] += v[:, :-1]
    total[:-1, :] += v[1:, :]
    total[1:, :] += v[:-1, :]
    count[:, :-1] += m[:, 1:]
    count[:, 1:] += m[:, :-1]
    count[:-1, :] += m[1:, :]
    count[1:, :] += m[:-1, :]
    return total, count


def red_black_sor(free, sources, sinks, obstacles=ObstacleCondition.NEUMANN,
                  omega: float | None = None, tolerance: float = TOLERANCE,
                  max_seconds: float = SOR_SECONDS, check_every: int = 25):
    """
    Solve the same discrete problem as ``solve_field`` by red-black SOR.

    The independent reference of the tests and the benchmark (Connolly's iterative method).
    Returns (potential with NaN on non-free cells, iterations, converged). Only cells connected
    to a sink should be compared; the others relax towards whatever their sources impose.
    """
    rows, cols = free.shape
    if omega is None:  # optimal for the Dirichlet square; measured best for these grids too
        omega = 2.0 / (1.0 + np.sin(np.pi / max(rows, cols)))
    unknown = free & ~sources & ~sinks
    v = np.where(sources & free, 1.0, 0.0)
    dirichlet = obstacles is ObstacleCondition.DIRICHLET
    _, degree = _neighbour_sum(v, free)
    if dirichlet:
        held = 4.0 - degree  # obstacle and border neighbours at V = 1
        degree = np.full(free.shape, 4.0)
    else:
        held = np.zeros(free.shape)
    degree = np.maximum(degree, 1.0)
    parity = np.add.outer(np.arange(rows), np.arange(cols)) % 2
    colours = [unknown & (parity == 0), unknown & (parity == 1)]
    started = time.perf_counter()
    iterations = 0
    while True:
        for colour in colours:
            total, _ = _neighbour_sum(v, free)
            target = (total + held) / degree
            v = np.where(colour, (1.0 - omega) * v + omega * target, v)
        iterations += 1
        if iterations % check_every == 0:
            total, _ = _neighbour_sum(v, free)
            residual = np.abs(total + held - degree * v)[unknown]
            if residual.size == 0 or residual.max() < tolerance:
                return np.where(free, v, np.nan), iterations, True
            if time.perf_counter() - started > max_seconds:
                return np.where(free, v, np.nan), iterations, False


def _median_ms(function, runs: int) -> float:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        function()
        times.append((time.perf_counter() - started) * 1e3)
    return statistics.median(times)


def main() -> int:
    """Print the table and the summary line."""
    print(f'field_bench: residual tolerance {TOLERANCE:g}, direct = median of {DIRECT_RUNS}, '
          f'SOR capped at {SOR_SECONDS:g} s (">" marks a capped run, its time a lower bound)')
    print(f'{"grid":>14} {"unknowns":>9} {"direct ms":>10} {"SOR ms":>11} {"SOR iters":>10} '
          f'{"speedup":>9} {"max |dV|":>9}')
    figures = {}
    previous = None
    for n in SIZES:
        for cluttered in (False, True):
            free, sources, sinks = bench_grid(n, cluttered)
            grid = Grid(RESOLUTION, (0.0, 0.0), free)
            field = solve_field(grid, sources, sinks)  # warm: the per-shape analysis is reused
            direct_ms = _median_ms(lambda: solve_field(grid, sources, sinks), DIRECT_RUNS)
            started = time.perf_counter()
            sor, iterations, converged = red_black_sor(free, sources, sinks)
            sor_ms = (time.perf_counter() - started) * 1e3
            reach = ~np.isnan(field.potential)
            difference = float(np.max(np.abs(sor[reach] - field.potential[reach])))
            name = f'{n}x{n} {"cluttered" if cluttered else "open"}'
            mark = '' if converged else '>'
            print(f'{name:>14} {int(reach.sum()):>9} {direct_ms:>10.2f} '
                  f'{mark + format(sor_ms, ".0f"):>11} {iterations:>10} '
                  f'{mark + format(sor_ms / direct_ms, ".0f"):>9} {difference:>9.1e}', flush=True)
            figures[(n, cluttered)] = (direct_ms, sor_ms)
        if previous is not None:
            ratio = figures[(n, True)][0] / figures[(previous, True)][0]
            print(f'{"":>14} cluttered direct cost x{ratio:.1f} for 4x the cells')
        previous = n
    world = load_world('two_walls')
    plan_global(world)  # warm imports and caches
    global_ms = statistics.median(plan_global(world).solve_ms for _ in range(5))
    plan = plan_global(world)
    print(f'global two_walls {plan.field.grid.shape[0]}x{plan.field.grid.shape[1]} at '
          f'{RESOLUTION} m: field {global_ms:.1f} ms (median of 5), path {plan.length_m:.2f} m, '
          f'min clearance {plan.min_clearance_m:.3f} m')
    local_ms, sor_ms = figures[(80, True)]
    print(f'field_bench: local80_ms={local_ms:.2f} sor80_ms={sor_ms:.0f} '
          f'speedup80={sor_ms / local_ms:.0f} global_two_walls_ms={global_ms:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
