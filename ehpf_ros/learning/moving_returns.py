"""
Returns of bodies that move, told apart from walls by scan-to-scan motion.

A wall stands where it stood a moment ago; a moving disc, a door swinging shut, a person walking by
stand where a scan of a moment ago saw through. So a return of a scan is *new* when a recent scan
saw through its place: both beams of that scan that bracket its bearing from there reached
:data:`THROUGH_M` or more beyond it. A standing surface between two beams that hit it lies between
their returns, so it cannot be new, unless it is thinner than the gap between beams (one beam of a
degree at 3 m spans 5 cm).

A body is seen as a run of neighbouring returns (a *segment*: beams in order whose returns lie
within :data:`SEGMENT_M` of each other). A moving body seen face on is new only in the part it
moved into; the rest of it (its trailing part) stood there a moment ago too. So in a segment with
at least :data:`MIN_NEW` new returns, every return within :data:`BODY_M` of one of them moves with
it (a disc passing a post is one segment with it: the post's returns near the disc are not mapped
while it passes, and the map keeps those it had); a lone new return (below that) moves on its own.
A body's silhouette, seen at a graze, spreads its last returns apart: a segment of at most
:data:`SILHOUETTE_RETURNS` beside a moving return, within :data:`SILHOUETTE_M`, moves with it. A
body that draws back along the beams is never new: the scan sees through where a reference's return
of it was, so a return within :data:`AWAY_M` of such a vacated one is new too.

A return at the edge of the range (within :data:`THROUGH_M` of it) can never be new: no beam
saw past it; nor can one of a body that comes out from behind a wall. So the map keeps such
returns at first; once returns of the same scan move, those the map took in the last
:data:`MAX_AGE_S` within :data:`BODY_M` of them are taken back (:meth:`MovingReturns.left_behind`),
unless a standing return of the scan confirms them.

What moves is left out of the map of what stands (:class:`ehpf_ros.learning.sensed_map.SensedMap`
keeps no return of it), so that neither the planner's next choices nor the optimiser's routes
plan round where a disc once was. The planner still sees it in every scan: the local field
takes the scan as it is, and the last check on each command (:mod:`ehpf_ros.planning.safety`)
keeps the robot further from it than from a wall. A body that stops is a wall again once it has
stood for :data:`MAX_AGE_S`, and forgotten once a beam passes through where it stood
(:func:`ehpf_ros.learning.sensed_map.contradicted`).

The references are the scans of the last :data:`MAX_AGE_S`, :data:`SPACING_S` apart; a return
is new if any of them at least :data:`MIN_AGE_S` old saw through it. A reference must show the
same world from nearly the same place: they are dropped when the sensor jumps more than
:data:`MAX_JUMP_M` from one scan to the next (the world reset between attempts) or time runs
back.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ehpf_ros.world.scan import typical_increment

MIN_AGE_S = 0.5  # [s] a reference scan is at least this old ...
MAX_AGE_S = 1.5  # [s] ... and at most this
SPACING_S = 0.25  # [s] scans kept as references are at least this far apart
THROUGH_M = 0.10  # [m] a reference beam saw through a return reaching this far beyond it
AWAY_M = 0.3  # [m] a return this near a reference return the scan sees through drew back
SEGMENT_M = 0.10  # [m] neighbouring returns this close belong to one body
MIN_NEW = 3  # new returns that make a segment a moving body ...
BODY_M = 0.5  # [m] ... as far as this from them: the widest body counted on
# A segment of at most SILHOUETTE_RETURNS returns next to a moving one, within SILHOUETTE_M, is
# the silhouette of the same body.
SILHOUETTE_M = 0.25  # [m]
SILHOUETTE_RETURNS = 2
CONFIRM_M = 0.03  # [m] a standing return this near one mapped lately confirms it
MAX_JUMP_M = 0.5  # [m] the sensor moved farther between two scans: the references go
GAP_INCREMENTS = 1.5  # beams farther apart than this many increments bracket nothing
# With range noise a point is seen through (seen_through) by this many noises more, along and
# across the beams: a noisy return of a wall's end lies off it, in the free wedge beside it.
NOISE_SIGMAS = 1.0
MAX_ACROSS_BEAMS = 10


@dataclass(frozen=True)
class _Reference:
    """A scan kept as a reference: where from, its beams sorted by bearing, how far each saw."""

    stamp_s: float
    origin: np.ndarray  # (2,) [m]
    bearings: np.ndarray  # (N,) [rad] in [0, 2 pi), sorted
    reach: np.ndarray  # (N,) [m] free along each beam up to here (-inf: invalid beam)
    gap_rad: float  # [rad] beams farther apart than this do not bracket a bearing
    hits: np.ndarray  # (H, 2) [m] its returns
    noise_m: float = 0.0  # [m] standard deviation of its range noise
    # (H,) bool: returns with a return of a neighbouring beam within SEGMENT_M (not lone)
    joined: np.ndarray | None = None


class MovingReturns:
    """The recent scans, and which returns of a new one moved (see the module docstring)."""

    def __init__(self):
        self._scans: deque[_Reference] = deque()
        self._last: tuple[float, np.ndarray] | None = None  # the latest scan's stamp, origin
        self._kept: deque[tuple[float, np.ndarray]] = deque()  # returns newly mapped, by scan
        self.moved = 0  # returns found moving, over the filter's life
        self.latest = np.zeros(0, dtype=bool)  # which beams of the latest scan hit what moved

    def copy(self) -> MovingReturns:
        """Return an independent copy; the references, immutable, are shared."""
        copy = MovingReturns()
        copy._scans = deque(self._scans)
        copy._last = self._last
        copy._kept = deque(self._kept)
        copy.moved = self.moved
        copy.latest = self.latest.copy()
        return copy

    def classify(self, origin_xy, angles_world: np.ndarray, ranges: np.ndarray,
                 range_max: float, stamp_s: float, noise_std_m: float = 0.0) -> np.ndarray:
        """
        Return which beams of a scan hit a body that moved, and keep the scan as a reference.

        ``ranges`` are cleaned REP 117 ranges (NaN invalid, ``inf`` or ``>= range_max`` no
        return), ``angles_world`` [rad] include the sensor's yaw, ``noise_std_m`` [m] the
        standard deviation of their noise (:func:`seen_through`). The bool mask is over the
        beams; a beam without a return is never moving.
        """
        origin = np.asarray(origin_xy, dtype=float).reshape(2)
        angles = np.asarray(angles_world, dtype=float).reshape(-1)
        r = np.asarray(ranges, dtype=float).reshape(-1)
        hit = np.isfinite(r) & (r < range_max)
        self._drop_stale(origin, float(stamp_s))
        references = [s for s in self._scans if stamp_s - s.stamp_s >= MIN_AGE_S]
        moving = np.zeros(len(r), dtype=bool)
        now = _reference(float(stamp_s), origin, angles, r, range_max, noise_std_m)
        if references and hit.any():
            beams = np.flatnonzero(hit)
            new = np.zeros(len(beams), dtype=bool)
            for scan in references:
                noise = math.hypot(scan.noise_m, now.noise_m)
                new |= seen_through(scan, now.hits, noise)
                # A lone return the scan now sees through was a spurious one (dust, a glint)
                # as often as a body: only a body seen by two beams or more drew back.
                vacated = scan.hits[seen_through(now, scan.hits, noise) & scan.joined]
                if len(vacated):  # a body that drew back along the beams
                    new |= cKDTree(vacated).query(now.hits, distance_upper_bound=AWAY_M)[0] \
                        <= AWAY_M
            moving[beams] = _moving_segments(now.hits, beams, new)
            self.moved += int(np.count_nonzero(moving))
        if not self._scans or stamp_s - self._scans[-1].stamp_s >= SPACING_S:
            self._scans.append(now)
        self.latest = moving
        return moving

    def kept(self, stamp_s: float, points: np.ndarray):
        """Note the returns (K, 2) [m] the map kept anew from the scan stamped ``stamp_s``."""
        if len(points):
            self._kept.append((float(stamp_s), np.asarray(points, dtype=float).reshape(-1, 2)))

    def left_behind(self, stamp_s: float, moving: np.ndarray, standing: np.ndarray) -> np.ndarray:
        """
        Return the returns mapped in the last :data:`MAX_AGE_S` that a moving body left behind.

        A body seen before it could be told moving (at the edge of the range, coming out from
        behind a wall) was mapped; once its returns of this scan (``moving``, (M, 2) [m]) move,
        what was mapped lately within :data:`BODY_M` of them was the same body, unless a return
        of this scan that stands (``standing``) confirms it.
        """
        while self._kept and stamp_s - self._kept[0][0] > MAX_AGE_S:
            self._kept.popleft()
        moving = np.asarray(moving, dtype=float).reshape(-1, 2)
        if not len(moving) or not self._kept:
            return np.zeros((0, 2))
        recent = np.vstack([points for _, points in self._kept])
        near = cKDTree(moving).query(recent, distance_upper_bound=BODY_M)[0] <= BODY_M
        if len(standing):
            near &= cKDTree(standing).query(recent, distance_upper_bound=CONFIRM_M)[0] > CONFIRM_M
        return recent[near]

    def _drop_stale(self, origin: np.ndarray, stamp_s: float):
        if self._last is not None:
            last_s, last_origin = self._last
            if stamp_s < last_s or math.dist(origin, last_origin) > MAX_JUMP_M:
                self._scans.clear()
                self._kept.clear()
        self._last = (stamp_s, origin)
        while self._scans and stamp_s - self._scans[0].stamp_s > MAX_AGE_S:
            self._scans.popleft()


def _reference(stamp_s: float, origin: np.ndarray, angles: np.ndarray, ranges: np.ndarray,
               range_max: float, noise_m: float = 0.0) -> _Reference:
    two_pi = 2.0 * np.pi
    order = np.argsort(np.mod(angles, two_pi), kind='stable')
    bearings = np.mod(angles[order], two_pi)
    r = ranges[order]
    reach = np.where(np.isnan(r), -np.inf, np.minimum(r, range_max))
    _, increment = typical_increment(bearings)
    hit = np.isfinite(ranges) & (ranges < range_max)
    hits = origin + ranges[hit, None] * np.stack([np.cos(angles[hit]), np.sin(angles[hit])],
                                                 axis=-1)
    beams = np.flatnonzero(hit)
    close = (np.diff(beams) == 1) & (np.hypot(*np.diff(hits, axis=0).T) <= SEGMENT_M)
    joined = np.zeros(len(hits), dtype=bool)
    joined[1:] |= close
    joined[:-1] |= close
    return _Reference(stamp_s, origin, bearings, reach, GAP_INCREMENTS * increment, hits,
                      noise_m, joined)


def seen_through(reference: _Reference, points: np.ndarray, noise_m: float = 0.0) -> np.ndarray:
    """
    Return which points (K, 2) [m] both reference beams bracketing them saw past.

    Past by :data:`THROUGH_M`; with range noise (``noise_m`` [m], of the two scans compared)
    by :data:`NOISE_SIGMAS` noises more, and so did the beams as far to either side (up to
    :data:`MAX_ACROSS_BEAMS`) as that much noise moves a return across them.
    """
    offset = points - reference.origin
    rho = np.hypot(*offset.T)
    phi = np.mod(np.arctan2(offset[:, 1], offset[:, 0]), 2.0 * np.pi)
    n = len(reference.bearings)
    after = np.searchsorted(reference.bearings, phi) % n
    before = (after - 1) % n
    spacing = np.mod(reference.bearings[after] - reference.bearings[before], 2.0 * np.pi)
    bracketed = (spacing <= reference.gap_rad) & (n > 1)
    beyond = rho + THROUGH_M
    reach = np.minimum(reference.reach[before], reference.reach[after])
    if noise_m > 0.0:
        beyond = beyond + NOISE_SIGMAS * noise_m
        # Noise moves a return across the beams too, off the end of a wall into the free wedge
        # beside it: the beams as far to either side must have seen past it as well.
        with np.errstate(invalid='ignore', divide='ignore'):
            across = np.ceil(NOISE_SIGMAS * noise_m * GAP_INCREMENTS / (rho * reference.gap_rad))
        across = np.where(np.isfinite(across), np.minimum(across, MAX_ACROSS_BEAMS), 0)
        for k in range(1, int(across.max(initial=0)) + 1):
            wide = across >= k
            reach[wide] = np.minimum(reach[wide], np.minimum(
                reference.reach[(before[wide] - k) % n], reference.reach[(after[wide] + k) % n]))
    return bracketed & (reach >= beyond)


def _moving_segments(points: np.ndarray, beams: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Return which returns moved: new ones, their segments, silhouettes beside them."""
    if len(points) < 2:
        return new.copy()
    joined = (np.diff(beams) == 1) & (np.hypot(*np.diff(points, axis=0).T) <= SEGMENT_M)
    segment = np.concatenate([[0], np.cumsum(~joined)])
    size = np.bincount(segment)
    fresh = np.bincount(segment, weights=new)
    moving = new.copy()
    for k in np.flatnonzero(fresh >= MIN_NEW):  # with the body's part that did not move yet
        members = np.flatnonzero(segment == k)
        ahead = points[members][new[members]]
        near = np.min(np.hypot(*(points[members, None, :] - ahead[None, :, :]).transpose(
            2, 0, 1)), axis=1) <= BODY_M
        moving[members[near]] = True
    # A body's silhouette, seen at a graze, lies beyond SEGMENT_M of the next return on it.
    beside = (np.diff(beams) == 1) & (np.hypot(*np.diff(points, axis=0).T) <= SILHOUETTE_M)
    edge = np.zeros(len(points), dtype=bool)
    edge[1:] |= beside & moving[:-1] & (size[segment[1:]] <= SILHOUETTE_RETURNS)
    edge[:-1] |= beside & moving[1:] & (size[segment[:-1]] <= SILHOUETTE_RETURNS)
    return moving | edge
