"""
Benchmark of the package's own geometry helpers against shapely, which could replace them.

Run as ``python bench/geometry_bench.py``. It times (best of several runs, fixed seed) the
distances of many points to many wall segments
(:func:`ehpf_ros.world.model.point_segment_distance`, every pair at once, against
``shapely.distance`` broadcast over points and line strings, with the geometries built once)
and the resampling of a polyline at 5 cm (:func:`ehpf_ros.learning.routes.resample` against
``shapely.line_interpolate_point``), checks that both agree, and prints one line each and a
machine-readable summary line.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys
import time

import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ehpf_ros.learning.routes import resample  # noqa: E402
from ehpf_ros.world.model import point_segment_distance  # noqa: E402

SEED = 0
RUNS = 15  # the best of this many runs is kept
POINTS, SEGMENTS = 2000, 40  # a scan's returns against a world's walls, about
POLYLINE_POINTS, STEP_M = 300, 0.05  # a driven path, resampled as the optimiser does [m]
AGREEMENT = 1e-9  # [m] both ways must give the same numbers to this


def best_ms(function) -> tuple[float, np.ndarray]:
    """Return the best wall time [ms] of RUNS calls and the last result."""
    best = math.inf
    for _ in range(RUNS):
        started = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - started)
    return best * 1e3, result


def shapely_resample(polyline: np.ndarray, step_m: float) -> np.ndarray:
    """Return the polyline resampled at arc-length spacing of at most ``step_m`` with shapely."""
    line = shapely.LineString(polyline)
    count = max(2, int(math.ceil(line.length / step_m)) + 1)
    return shapely.get_coordinates(
        shapely.line_interpolate_point(line, np.linspace(0.0, line.length, count)))


def main() -> int:
    """Print both timings per helper; exit 1 if the two ways disagree."""
    rng = np.random.default_rng(SEED)
    points = rng.uniform(0.0, 10.0, (POINTS, 2))
    segments = rng.uniform(0.0, 10.0, (SEGMENTS, 4))
    ours_ms, ours = best_ms(lambda: point_segment_distance(points, segments))
    shapes = shapely.points(points)[:, None], shapely.linestrings(segments.reshape(-1, 2, 2))[None]
    theirs_ms, theirs = best_ms(lambda: shapely.distance(*shapes))
    distance_gap = float(np.abs(ours - theirs).max())
    print(f'point-segment distances {POINTS} x {SEGMENTS}: numpy {ours_ms:.2f} ms, shapely '
          f'{theirs_ms:.2f} ms ({theirs_ms / ours_ms:.1f} x), largest difference '
          f'{distance_gap:.1e} m')
    polyline = np.cumsum(rng.uniform(-0.3, 0.5, (POLYLINE_POINTS, 2)), axis=0)
    ours_rs_ms, ours_rs = best_ms(lambda: resample(polyline, STEP_M))
    theirs_rs_ms, theirs_rs = best_ms(lambda: shapely_resample(polyline, STEP_M))
    resample_gap = float(np.abs(ours_rs - theirs_rs).max())
    print(f'resample {POLYLINE_POINTS} points at {STEP_M:g} m ({len(ours_rs)} out): numpy '
          f'{ours_rs_ms:.3f} ms, shapely {theirs_rs_ms:.3f} ms '
          f'({theirs_rs_ms / ours_rs_ms:.1f} x), largest difference {resample_gap:.1e} m')
    agree = distance_gap <= AGREEMENT and resample_gap <= AGREEMENT
    print(f'geometry_bench: distance_numpy_ms={ours_ms:.2f} distance_shapely_ms={theirs_ms:.2f} '
          f'resample_numpy_ms={ours_rs_ms:.3f} resample_shapely_ms={theirs_rs_ms:.3f} '
          f'agree={agree}')
    return 0 if agree else 1


if __name__ == '__main__':
    sys.exit(main())
