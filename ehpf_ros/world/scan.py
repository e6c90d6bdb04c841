"""
A range scan read as geometry: REP 117 cleaning, the returns, the wedges its beams swept.

Beams follow REP 117 once cleaned (:func:`clean_ranges`): a finite range is a return (a hit),
``+inf`` is no return within the sensor range, NaN is an invalid reading. Angles are in radians
(REP 103): ``angles_body`` are relative to the robot heading, ``angles_world`` include the yaw.

Only space that the beams actually swept counts as seen. The wedge between two adjacent beams
is swept up to the SHORTER of their two ranges (an ``inf`` beam counts as the sensor range, a NaN
beam as zero), so that thin things seen between two beams, such as a wall seen end-on, leave the
cells beside them unknown rather than free.

Invalid beams are missing information, not walls and not free space. A short run of them (at
most :data:`MAX_BRIDGED_INVALID` beams) between two valid neighbours is bridged
(:func:`bridge_invalid`): it sweeps as far as the shorter of those neighbours, as the wedge
between two adjacent beams does, and it continues a free arc when both neighbours saw nothing;
it never adds a return. Anything the run could hide would have to be narrower than the run's
wedge, and the next scans (whose invalid beams fall elsewhere) see it. A longer run stays
unknown: a shadow inside the range that free space keeps off and that a shadow frontier faces.
Where both neighbours of a short run returned from points closer together than the robot's
diameter, :func:`fill_invalid_returns` (which the nodes apply to every scan) gives the run the
returns of the line between them, so that the returns the planner remembers show a surface
without holes that the robot could not pass through anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from ehpf_ros.world.grid import Grid

# A gap between two angularly adjacent beams wider than this many typical beam increments is
# outside the field of view (the back of a 180 degree sensor), not a wedge that was swept.
MAX_WEDGE_INCREMENTS = 1.5
# Longest run of consecutive invalid (NaN) beams that is bridged by its valid neighbours. What
# such a run could hide is narrower than its wedge (7 increments of 1 degree: 18 cm at 1.5 m),
# and a random dropout of 30 % leaves a longer run among 360 beams in about one scan in 18.
MAX_BRIDGED_INVALID = 6


# Range noise (:func:`range_noise_std`, :func:`denoise_ranges`). The noise is read from how far
# each return lies off the line through the returns of its two neighbouring beams, where those
# lie at most NOISE_SPACING_M apart across the beams; a scan with fewer such triples than
# MIN_NOISE_TRIPLES tells nothing of its noise (0). A median of n neighbouring ranges keeps
# about 1.25 / sqrt(n) of the noise: the median takes as many as leave RESIDUAL_NOISE_M, from
# beams within MAX_SMOOTHING_M across the beams on either side and within JUMP_SIGMAS noises
# (of a difference of two ranges) of the beam's own range, so that the edges of what was seen
# stay where they are. The planner keeps its margins from returns scattered by up to about
# 2 cm (a return 3 sigmas in front of a wall lies within the hard margin); 5 cm, the noise of
# a cheap lidar at 1 m (5 % of the range), closes the ways round walls.
NOISE_SPACING_M = 0.1  # [m]
MIN_NOISE_TRIPLES = 20
# [m] the shape of clean surfaces (corners, round posts, walls seen at a graze) reads as up to
# 5 mm of noise: less than this reads as none
NOISE_FLOOR_M = 0.006
RESIDUAL_NOISE_M = 0.01  # [m]
MAX_SMOOTHING_M = 0.15  # [m]
JUMP_SIGMAS = 3.0
MEDIAN_EFFICIENCY = 1.2533  # sqrt(pi / 2): noise of a median of n over noise / sqrt(n)
# Lone returns (:class:`LoneReturns`)
LONE_JOIN_M = 0.1  # [m] a return of a neighbouring beam this near: not lone
LONE_CONFIRM_M = 0.05  # [m] a return of the scan before this near (and a beam spacing): seen
LONE_MAX_GAP_S = 1.0  # [s]
LONE_MAX_JUMP_M = 0.5  # [m]


class ScanError(ValueError):
    """A malformed scan: no beams, or ranges and angles that disagree in length or shape."""


@dataclass(frozen=True)
class Swept:
    """What one scan saw on a grid: the swept cells and the world points of the returns."""

    free: np.ndarray  # bool (rows, cols): cells swept by the beams strictly before any hit
    hits: np.ndarray  # float (H, 2): world x, y [m] of every return within the range
    # bool (rows, cols): cells within the range in a wedge beside an invalid beam left unbridged
    blind: np.ndarray | None = None


def clean_ranges(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """
    Return the ranges with REP 117 meanings made explicit: NaN invalid, +inf no return.

    NaN, negative, ``-inf`` (REP 117: too close to measure) and below-``range_min`` readings
    become NaN (invalid: nothing is known along that beam; the sensor sits within the robot, so
    a point too close to measure is no wall to plan round); ``+inf`` and readings at or beyond
    ``range_max`` become ``+inf`` (the beam saw nothing up to its range). Every other reading
    is a return at that distance [m].
    """
    r = np.array(ranges, dtype=float, copy=True).reshape(-1)
    with np.errstate(invalid='ignore'):
        low = range_min if range_min > 0.0 else 0.0  # a NaN limit: the physical one
        invalid = np.isnan(r) | (r < low) | (r == -np.inf)
        no_return = ~invalid & (r >= range_max)
    r[invalid] = np.nan
    r[no_return] = np.inf
    return r


def check_scan(angles: np.ndarray, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return angles and ranges as 1-D float arrays, or raise :class:`ScanError`."""
    a = np.asarray(angles, dtype=float)
    r = np.asarray(ranges, dtype=float)
    if a.ndim != 1 or r.ndim != 1:
        raise ScanError(f'angles and ranges must be 1-D, got shapes {a.shape} and {r.shape}')
    if len(a) == 0:
        raise ScanError('the scan has no beams')
    if len(a) != len(r):
        raise ScanError(f'{len(r)} ranges for {len(a)} beam angles')
    if not np.all(np.isfinite(a)):
        raise ScanError('beam angles must be finite')
    return a, r


def hit_points(origin_xy, angles_world: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Return the (H, 2) world points [m] of the finite returns, in beam order."""
    a, r = check_scan(angles_world, ranges)
    hit = np.isfinite(r)
    x0, y0 = float(origin_xy[0]), float(origin_xy[1])
    return np.stack([x0 + r[hit] * np.cos(a[hit]), y0 + r[hit] * np.sin(a[hit])], axis=-1)


def typical_increment(sorted_angles: np.ndarray) -> tuple[np.ndarray, float]:
    """Return the gap [rad] from each angle (sorted, in [0, 2 pi)) to the next, and the median."""
    width = np.mod(np.roll(sorted_angles, -1) - sorted_angles, 2.0 * np.pi)
    increment = float(np.median(width[width > 0.0])) if np.any(width > 0.0) else 0.0
    return width, increment


def bridge_invalid(angles_world: np.ndarray, ranges: np.ndarray,
                   max_run: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the ranges with short runs of invalid beams bridged, and where each beam's came from.

    ``ranges`` are cleaned (:func:`clean_ranges`). A run of at most ``max_run`` NaN beams whose
    two angular neighbours are valid, every gap on the way one of the field of view (at most
    :data:`MAX_WEDGE_INCREMENTS` typical increments), takes the shorter of the neighbours'
    ranges (``inf`` when neither returned). Returns ``(bridged, source)``: the ranges, with NaN
    left where nothing bridges, and per beam the index of the valid beam whose range it holds
    (its own for a valid beam, -1 for one left invalid). A bridged beam is not a return: only
    ``ranges`` says where something was hit.
    """
    a, r = check_scan(angles_world, ranges)
    max_run = MAX_BRIDGED_INVALID if max_run is None else max_run
    bridged = r.copy()
    source = np.where(np.isnan(r), -1, np.arange(len(r)))
    invalid = np.isnan(r)
    if not invalid.any() or invalid.all() or len(r) < 3:
        return bridged, source
    order = np.argsort(np.mod(a, 2.0 * np.pi), kind='stable')
    width, increment = typical_increment(np.mod(a[order], 2.0 * np.pi))
    linked = width <= MAX_WEDGE_INCREMENTS * increment  # sorted beam k and k + 1 are adjacent
    n = len(r)
    for first, last in beam_runs(invalid[order], wraps=True):
        length = (last - first) % n + 1
        left, right = (first - 1) % n, (last + 1) % n
        if length > max_run or not linked[(left + np.arange(length + 1)) % n].all():
            continue
        run = order[(first + np.arange(length)) % n]
        nearer = order[left] if not r[order[left]] > r[order[right]] else order[right]
        bridged[run] = r[nearer]
        source[run] = nearer
    return bridged, source


def fill_invalid_returns(angles: np.ndarray, ranges: np.ndarray, max_gap_m: float,
                         max_run: int | None = None) -> np.ndarray:
    """
    Return the ranges with short runs of invalid beams between two close returns filled in.

    ``ranges`` are cleaned (:func:`clean_ranges`), ``angles`` [rad] in any frame. A run of at
    most ``max_run`` (default :data:`MAX_BRIDGED_INVALID`) NaN beams whose two angular
    neighbours both returned, at points less than ``max_gap_m`` apart, gets the returns of the
    straight line between those two points: the surface they lie on most likely goes on
    between them, and a gap narrower than ``max_gap_m`` (the robot's diameter) is no way
    through for the robot anyway. Other invalid beams stay NaN (see :func:`bridge_invalid`).
    """
    a, r = check_scan(angles, ranges)
    max_run = MAX_BRIDGED_INVALID if max_run is None else max_run
    filled = r.copy()
    invalid = np.isnan(r)
    if not invalid.any() or invalid.all() or len(r) < 3:
        return filled
    order = np.argsort(np.mod(a, 2.0 * np.pi), kind='stable')
    width, increment = typical_increment(np.mod(a[order], 2.0 * np.pi))
    linked = width <= MAX_WEDGE_INCREMENTS * increment
    n = len(r)
    for first, last in beam_runs(invalid[order], wraps=True):
        length = (last - first) % n + 1
        left, right = order[(first - 1) % n], order[(last + 1) % n]
        if (length > max_run or not np.isfinite(r[left]) or not np.isfinite(r[right])
                or not linked[((first - 1) % n + np.arange(length + 1)) % n].all()):
            continue
        p = r[left] * np.array([np.cos(a[left]), np.sin(a[left])])
        q = r[right] * np.array([np.cos(a[right]), np.sin(a[right])])
        if np.linalg.norm(q - p) >= max_gap_m:
            continue
        run = order[(first + np.arange(length)) % n]
        t = _range_on_line(a[run], p, q)
        filled[run] = np.where(np.isfinite(t) & (t > 0.0), t, np.nan)
    return filled


def _sorted_neighbours(angles: np.ndarray, reach: int):
    """
    Return the beams in angular order and, per beam, its neighbours up to ``reach`` beams off.

    ``(order, neighbour, linked, increment)``: ``neighbour[k, j]`` is the index into ``order``
    of the beam ``j - reach`` places from sorted beam ``k``, and ``linked[k, j]`` whether every
    gap on the way is one of the field of view (at most :data:`MAX_WEDGE_INCREMENTS` typical
    increments; a full circle wraps, the back of a narrower field of view does not);
    ``increment`` [rad] the typical one (:func:`typical_increment`).
    """
    order = np.argsort(np.mod(angles, 2.0 * np.pi), kind='stable')
    width, increment = typical_increment(np.mod(angles[order], 2.0 * np.pi))
    gap = ~(width <= MAX_WEDGE_INCREMENTS * increment)  # sorted beam k and k + 1 not adjacent
    n = len(angles)
    offsets = np.arange(-reach, reach + 1)
    neighbour = np.mod(np.arange(n)[:, None] + offsets[None, :], n)
    # Gaps crossed on the way from beam k to its neighbour: a cumulative count, unwrapped.
    crossed = np.concatenate([[0], np.cumsum(np.tile(gap, 3))])
    start = np.arange(n)[:, None] + n
    lo, hi = np.minimum(start, start + offsets), np.maximum(start, start + offsets)
    linked = (crossed[hi] - crossed[lo] == 0) & (np.abs(offsets) < n)[None, :]
    return order, neighbour, linked, increment


def range_noise_std(angles: np.ndarray, ranges: np.ndarray) -> float:
    """
    Return the standard deviation [m] of a scan's range noise, read from the scan alone.

    ``ranges`` are cleaned (:func:`clean_ranges`), ``angles`` [rad] in the sensor's frame. Each
    return between two neighbouring returns at most :data:`NOISE_SPACING_M` apart across the
    beams is compared with where its beam meets the line through them: the difference is 0 on
    a straight wall seen at any angle, and has 1.5 sigma^2 of variance for independent noise
    on the three ranges. The median absolute difference is robust to the few triples that
    straddle a corner or an edge. 0 where fewer than :data:`MIN_NOISE_TRIPLES` triples tell,
    or for less than :data:`NOISE_FLOOR_M`.
    """
    a, r = check_scan(angles, ranges)
    if len(r) < 3:
        return 0.0
    order, neighbour, linked, _ = _sorted_neighbours(a, 1)
    a, r = a[order], r[order]
    before, after = neighbour[:, 0], neighbour[:, 2]
    with np.errstate(invalid='ignore'):
        tell = linked[:, 0] & linked[:, 2] & np.isfinite(r[before]) & np.isfinite(r) \
            & np.isfinite(r[after])
        spacing = np.abs(np.mod(a[after] - a[before] + np.pi, 2.0 * np.pi) - np.pi) * r
        tell &= spacing <= 2.0 * NOISE_SPACING_M
    if np.count_nonzero(tell) < MIN_NOISE_TRIPLES:
        return 0.0
    k = np.flatnonzero(tell)
    p = r[before[k], None] * np.stack([np.cos(a[before[k]]), np.sin(a[before[k]])], axis=-1)
    q = r[after[k], None] * np.stack([np.cos(a[after[k]]), np.sin(a[after[k]])], axis=-1)
    met = _range_on_line(a[k], p, q)
    off = (r[k] - met)[np.isfinite(met)]
    if len(off) < MIN_NOISE_TRIPLES:
        return 0.0
    mad = float(np.median(np.abs(off - np.median(off))))
    noise = 1.4826 * mad / math.sqrt(1.5)
    return noise if noise >= NOISE_FLOOR_M else 0.0


def _range_on_line(angles: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Return the range [m] at which each beam (angles [rad]) meets the line through p and q."""
    d = q - p
    with np.errstate(divide='ignore', invalid='ignore'):
        return (p[..., 0] * d[..., 1] - p[..., 1] * d[..., 0]) / (
            np.cos(angles) * d[..., 1] - np.sin(angles) * d[..., 0])


def denoise_ranges(angles: np.ndarray, ranges: np.ndarray, noise_std_m: float) -> np.ndarray:
    """
    Return the ranges of a scan with ``noise_std_m`` [m] of range noise, smoothed to about 1 cm.

    ``ranges`` are cleaned (:func:`clean_ranges`), ``angles`` [rad] in the sensor's frame. Each
    return takes the median of its own and its neighbours' ranges: as many beams on either side
    as bring the noise down to :data:`RESIDUAL_NOISE_M` (none for less noise than that), of
    those within :data:`MAX_SMOOTHING_M` across the beams and within :data:`JUMP_SIGMAS` noises
    of a difference of two ranges of its own (the same surface, so that an edge, a post or a
    door's jamb stays where it was seen). A median keeps straight walls at any angle where they
    are. Beams without a return and invalid beams stay as they are, and lend no range.
    """
    a, r = check_scan(angles, ranges)
    wanted = (MEDIAN_EFFICIENCY * noise_std_m / RESIDUAL_NOISE_M) ** 2  # beams in the median
    reach = min(int(math.ceil((wanted - 1.0) / 2.0)), (len(r) - 1) // 2) if wanted > 1.0 else 0
    if reach < 1:
        return r.copy()
    order, neighbour, linked, _ = _sorted_neighbours(a, reach)
    a, r_sorted = a[order], r[order]
    values = r_sorted[neighbour]
    across = np.abs(np.mod(a[neighbour] - a[:, None] + np.pi, 2.0 * np.pi) - np.pi)
    with np.errstate(invalid='ignore'):
        same = linked & np.isfinite(values) & (across * r_sorted[:, None] <= MAX_SMOOTHING_M)
        same &= np.abs(values - r_sorted[:, None]) <= JUMP_SIGMAS * math.sqrt(2.0) * noise_std_m
    values = np.where(same, values, np.nan)
    hit = np.isfinite(r_sorted)
    smoothed = r_sorted.copy()
    smoothed[hit] = np.nanmedian(values[hit], axis=1)  # each holds its own range at least
    result = np.empty_like(r)
    result[order] = smoothed
    return result


class LoneReturns:
    """
    A speckle filter over time: lone returns that the scan before did not show are left out.

    Dust, a glint or a lidar's own fault puts a return where nothing stands, now and then on
    a beam of its own. A return is *lone* where neither neighbouring beam returned within
    :data:`LONE_JOIN_M` (and three noises of a difference of two ranges) of it, nor lies that
    near the line through two neighbours' returns: a wall or a post seen by two beams or more,
    a wall seen at a graze, is never lone. A lone return stands only where a return of the
    scan before, or something already known (``known_distance``: the map's distance [m] to its
    obstacles), lies within :data:`LONE_CONFIRM_M`, the spacing of the beams there and three
    noises of it, or a return the scan before left out lies within :data:`LONE_CONFIRM_M` and
    three noises: a thin post is seen again from 5 cm further on, or was mapped, a spurious
    return almost never (those left out would confirm each other where they crowd, near the
    sensor, at the spacing of the beams). Left out, its beam reads NaN (REP 117: invalid), as a
    lost beam does.
    A scan more than :data:`LONE_MAX_GAP_S` after the one before, or from more than
    :data:`LONE_MAX_JUMP_M` away, has nothing to be checked against and is taken as it is.
    """

    def __init__(self):
        # The scan before: stamp [s], origin (2,) [m], its returns kept and left out (K, 2) [m]
        self._previous: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.left_out = 0  # lone returns left out, over the filter's life

    def confirmed(self, stamp_s: float, origin_xy, angles_world: np.ndarray,
                  ranges: np.ndarray, noise_std_m: float = 0.0,
                  known_distance: Callable[[np.ndarray], np.ndarray] | None = None
                  ) -> np.ndarray:
        """Return the cleaned ranges with the unconfirmed lone returns NaN; keep the scan."""
        a, r = check_scan(angles_world, ranges)
        origin = np.asarray(origin_xy, dtype=float).reshape(2)
        hit = np.isfinite(r)
        points = origin + np.where(hit, r, 0.0)[:, None] * np.stack([np.cos(a), np.sin(a)], -1)
        previous = self._previous
        self._previous = (float(stamp_s), origin, points[hit], np.zeros((0, 2)))  # as it is
        if (previous is None or not 0.0 < stamp_s - previous[0] <= LONE_MAX_GAP_S
                or math.dist(origin, previous[1]) > LONE_MAX_JUMP_M or len(r) < 3):
            return r.copy()
        order, neighbour, linked, increment = _sorted_neighbours(a, 2)
        join = LONE_JOIN_M + JUMP_SIGMAS * math.sqrt(2.0) * noise_std_m
        p, a_sorted, r_sorted, h = points[order] - origin, a[order], r[order], hit[order]
        alone = h.copy()
        for side in (1, 3):
            other = neighbour[:, side]
            near = np.hypot(*(p[other] - p).T) <= join
            alone &= ~(linked[:, side] & h[other] & near)
        # A wall seen at a graze spreads its returns far apart along the beams, in a line: a
        # return on the line through two neighbours' returns (one on either side, or the next
        # two on one side, where it is the last the wall gave) is of that wall.
        for first, second in ((1, 3), (0, 1), (3, 4)):
            one, two = neighbour[:, first], neighbour[:, second]
            both = linked[:, first] & linked[:, second] & h[one] & h[two]
            with np.errstate(invalid='ignore'):
                on_line = np.abs(_range_on_line(a_sorted, p[one], p[two]) - r_sorted) <= join
            alone &= ~(both & on_line)
        lone = order[alone]
        if not len(lone):
            return r.copy()  # every return kept: the scan's as the next one's reference
        tight = LONE_CONFIRM_M + JUMP_SIGMAS * noise_std_m
        radius = tight + r[lone] * increment
        seen = np.zeros(len(lone), dtype=bool)
        for earlier, within in ((previous[2], radius), (previous[3], np.full(len(lone), tight))):
            if len(earlier):
                seen |= cKDTree(earlier).query(points[lone],
                                               distance_upper_bound=within.max())[0] <= within
        if known_distance is not None and not seen.all():
            seen[~seen] = known_distance(points[lone[~seen]]) <= radius[~seen]
        result = r.copy()
        out = lone[~seen]
        result[out] = np.nan
        self.left_out += len(out)
        self._previous = (float(stamp_s), origin, points[np.isfinite(result)], points[out])
        return result


def usable_ranges(angles: np.ndarray, ranges: np.ndarray, range_limits: tuple[float, float],
                  sensor_range_m: float, max_gap_m: float,
                  noise_std_m: float = -1.0) -> tuple[np.ndarray, float, float]:
    """
    Return a scan's ranges as planner and map use them, the range [m] they are cut at, the noise.

    The range is the smaller of the scan's ``range_limits`` (min, max) [m] maximum and
    ``sensor_range_m``; the ranges are cleaned within it (:func:`clean_ranges`, REP 117),
    smoothed for ``noise_std_m`` [m] of range noise (:func:`denoise_ranges`; negative: the
    noise :func:`range_noise_std` reads from the scan itself, 0: as they are) and short runs
    of invalid beams between returns closer than ``max_gap_m`` filled in
    (:func:`fill_invalid_returns`). The noise is ``noise_std_m`` or the one read [m], that of
    the ranges as the scan gave them.
    """
    range_min, range_max = range_limits
    range_max = min(range_max, sensor_range_m)
    cleaned = clean_ranges(ranges, range_min, range_max)
    noise = range_noise_std(angles, cleaned) if noise_std_m < 0.0 else noise_std_m
    smoothed = denoise_ranges(angles, cleaned, noise)
    return fill_invalid_returns(angles, smoothed, max_gap_m), range_max, noise


def wedge_bounds(angles_world: np.ndarray, ranges: np.ndarray, range_max: float):
    """
    Return the wedges between angularly adjacent beams and how far each was swept.

    Returns ``(start, width, bound)``: for wedge k, the angle [rad] of its first beam in
    [0, 2 pi), its angular width [rad], and the radius [m] it is swept to (the shorter of its
    two beams; ``inf`` counts as ``range_max``, NaN as 0, a bridged invalid beam as its
    :func:`bridge_invalid` range). Gaps wider than :data:`MAX_WEDGE_INCREMENTS` typical
    increments (outside the field of view) get bound 0.
    """
    a, r = check_scan(angles_world, ranges)
    r, _ = bridge_invalid(a, r)
    start, width, adjacent, r = _sorted_wedges(a, r)
    return start, width, _bound(r, adjacent, range_max)


def _sorted_wedges(angles_world: np.ndarray, ranges: np.ndarray):
    """
    Return the beams in angular order as wedges: ``(start, width, adjacent, ranges)``.

    ``start`` in [0, 2 pi) and ``width`` [rad] as :func:`wedge_bounds` gives them, whether each
    wedge is one of the field of view (at most :data:`MAX_WEDGE_INCREMENTS` typical increments
    wide), and ``ranges`` in the same order.
    """
    order = np.argsort(np.mod(angles_world, 2.0 * np.pi), kind='stable')
    start = np.mod(angles_world[order], 2.0 * np.pi)
    if len(start) == 1:
        return start, np.zeros(1), np.zeros(1, dtype=bool), ranges[order]
    width, increment = typical_increment(start)
    return start, width, width <= MAX_WEDGE_INCREMENTS * increment, ranges[order]


def _bound(sorted_ranges: np.ndarray, adjacent: np.ndarray, range_max: float) -> np.ndarray:
    """Return how far [m] each wedge of :func:`_sorted_wedges` is swept (:func:`wedge_bounds`)."""
    reach = np.where(np.isnan(sorted_ranges), 0.0, np.minimum(sorted_ranges, range_max))
    return np.where(adjacent, np.minimum(reach, np.roll(reach, -1)), 0.0)


def sweep(grid: Grid, origin_xy, angles_world: np.ndarray, ranges: np.ndarray,
          range_max: float) -> Swept:
    """
    Return the cells of ``grid`` that one scan swept, and the scan's hit points.

    A cell is swept when its centre lies inside a wedge between two adjacent beams and closer
    than that wedge's bound (the shorter of the two ranges), and, next to a return, short of the
    hit by half a cell diagonal so that the cell holding a hit is never swept. ``ranges`` are
    cleaned REP 117 ranges (:func:`clean_ranges`): ``inf`` beams sweep to ``range_max``, short
    runs of NaN beams as their neighbours suggest (:func:`bridge_invalid`), other NaN beams
    nothing. The cell holding the sensor is swept if any beam is valid.
    """
    a, r = check_scan(angles_world, ranges)
    r = np.where(np.isfinite(r) & (r >= range_max), np.inf, r)
    hits = hit_points(origin_xy, a, r)
    free = np.zeros(grid.shape, dtype=bool)
    bridged, _ = bridge_invalid(a, r)
    start, _, adjacent, sorted_r = _sorted_wedges(a, bridged)
    bound = _bound(sorted_r, adjacent, range_max)
    # Pull hit-bounded wedges in by half a cell diagonal: the cell that holds a hit stays unseen.
    hit_margin = grid.resolution * np.sqrt(0.5)
    wedge_hit = np.isfinite(sorted_r) | np.isfinite(np.roll(sorted_r, -1))
    bound = np.where(wedge_hit, bound - hit_margin, bound)

    # Only the cells inside the range's bounding box can be swept: work on that window.
    lo = grid.cell_of(np.asarray(origin_xy, float) - range_max)
    hi = grid.cell_of(np.asarray(origin_xy, float) + range_max) + 1
    lo = np.clip(lo, 0, grid.shape)
    hi = np.clip(hi, 0, grid.shape)
    blind = np.zeros(grid.shape, dtype=bool)
    if np.any(hi <= lo):
        return Swept(free, hits, blind)
    res = grid.resolution
    dx = grid.origin[0] + (np.arange(lo[1], hi[1]) + 0.5) * res - float(origin_xy[0])
    dy = grid.origin[1] + (np.arange(lo[0], hi[0]) + 0.5) * res - float(origin_xy[1])
    dx, dy = np.broadcast_arrays(dx[None, :], dy[:, None])
    radius = np.hypot(dx, dy)
    theta = np.mod(np.arctan2(dy, dx), 2.0 * np.pi)
    wedge = np.searchsorted(start, theta, side='right') - 1  # -1 wraps to the last wedge
    window = radius < bound[wedge]
    origin_cell = grid.cell_of(np.asarray(origin_xy, float))
    if grid.contains(origin_cell) and np.any(~np.isnan(r)):
        window[origin_cell[0] - lo[0], origin_cell[1] - lo[1]] = True
    free[lo[0]:hi[0], lo[1]:hi[1]] = window
    blind_wedge = (np.isnan(sorted_r) | np.isnan(np.roll(sorted_r, -1))) & adjacent
    blind[lo[0]:hi[0], lo[1]:hi[1]] = blind_wedge[wedge] & ~window & (radius < range_max)
    return Swept(free, hits, blind)


def beam_runs(no_return: np.ndarray, wraps: bool) -> list[tuple[int, int]]:
    """
    Return the (first, last) indices (inclusive) of the runs of True in angular beam order.

    With ``wraps`` (a full circle) a run may pass from the last beam to the first, and then
    ``last < first``; a scan with every beam True is one run ``(0, n - 1)``.
    """
    n = len(no_return)
    if no_return.all():
        return [(0, n - 1)]
    flags = no_return.astype(np.int8)
    edges = np.diff(np.concatenate([[0], flags, [0]]))
    starts = list(np.flatnonzero(edges == 1))
    stops = list(np.flatnonzero(edges == -1) - 1)
    if wraps and len(starts) > 1 and starts[0] == 0 and stops[-1] == n - 1:
        starts[0] = starts.pop()
        stops.pop()
    return [(int(a), int(b)) for a, b in zip(starts, stops)]
