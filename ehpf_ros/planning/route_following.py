"""
Following a route of via points: what kind of route it is, and the stretch to drive next.

From attempt 2 on the planner follows a route: the optimiser's evolved one, or the way it knows
(:func:`ehpf_ros.learning.known_way.known_way`). It drives the route itself, stretch by stretch,
since the route was planned and checked on the sensed map with the same clearance model
(:mod:`ehpf_ros.learning.clearance`): inflating the walls again for a local field would refuse the
narrow passages the route was allowed through. A stretch runs from the robot through the next
via points up to the first joint sharper than the turn-on-the-spot angle, so the robot turns
at such a joint instead of cutting its corner.

A route is a *bet* where it crosses space no scan has shown (EXPLORE mode), *proven* where it
lies in sensed free space or along driven paths. The planner gives a bet up once the distance
driven plus the known way on would exceed ``1 + explore_budget`` times the best proven length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from ehpf_ros.learning.clearance import Clearance
from ehpf_ros.learning.known_way import known_way, map_route, ProvenPaths, route_model
from ehpf_ros.learning.routes import Mode, route_is_safe
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.control import project_onto_path
from ehpf_ros.planning.local_problem import line_samples
from ehpf_ros.world.grid import Grid
from ehpf_ros.world.model import path_length, wrap_angle

UNKNOWN_BET_M = 0.05  # [m] a route crossing more unknown space than this is a bet
START_TOLERANCE_M = 0.5  # [m] an offered route must start this close to the robot
JOINT_TOLERANCE_M = 0.06  # [m] a stretch's last via point counts as reached this close
BUDGET_CHECK_S = 0.5  # [s] simulated time between two looks at a bet's budget
MIN_GAIN_M = 0.05  # [m] a new bet must cost this much less than the known way
MAX_LOST_BETS = 1  # bets given up in a run after which its later attempts take none


class RouteKind(Enum):
    """What a route rests on."""

    PROVEN = 'proven'  # sensed free space and driven paths only
    BET = 'bet'  # crosses unseen space


@dataclass
class RouteRecord:
    """What an attempt did with routes: for the status, the log and results.json."""

    kind: RouteKind | None = None  # of the route followed now (None: exploring)
    bets: int = 0  # routes through unseen space taken up
    bets_abandoned: int = 0  # of those, given up (blocked or over budget) for the known way
    refused: int = 0  # routes refused by the clearance check
    replans: int = 0  # routes replanned on the way (blocked, stuck or over budget)
    abandoned_at: list[tuple[float, float]] = field(default_factory=list)  # (x, y) [m]
    replanned_at: list[tuple[float, float]] = field(default_factory=list)  # (x, y) [m]

    def abandon_bet(self, xy):
        """Count the bet followed now as given up at ``xy``."""
        self.bets_abandoned += 1
        self.abandoned_at.append((float(xy[0]), float(xy[1])))


def route_kind(unknown_m: float) -> RouteKind:
    """Return the kind of a route that crosses ``unknown_m`` metres of unseen space."""
    return RouteKind.BET if unknown_m > UNKNOWN_BET_M else RouteKind.PROVEN


def stretch_end(route: np.ndarray, first: int, joint_rad: float) -> int:
    """
    Return the index of the last via point of the stretch that starts at via point ``first``.

    The stretch ends at the first via point after ``first`` where the route turns by more than
    ``joint_rad``, or at the route's end.
    """
    route = np.asarray(route, dtype=float)
    for j in range(first, len(route) - 1):
        incoming = route[j] - route[j - 1] if j > 0 else None
        outgoing = route[j + 1] - route[j]
        if incoming is None or np.hypot(*incoming) < 1e-9 or np.hypot(*outgoing) < 1e-9:
            continue
        turn = wrap_angle(math.atan2(outgoing[1], outgoing[0])
                          - math.atan2(incoming[1], incoming[0]))
        if abs(turn) > joint_rad and j > first:
            return j
    return len(route) - 1


def stretch_from(xy, route: np.ndarray, first: int, joint_rad: float) -> tuple[np.ndarray, int]:
    """Return the polyline from ``xy`` through the stretch from via ``first``, and its end."""
    last = stretch_end(route, first, joint_rad)
    points = np.vstack([np.asarray(xy, dtype=float).reshape(1, 2), route[first:last + 1]])
    return points, last


def over_budget(driven_m: float, way_on_m: float, best_m: float, budget: float) -> bool:
    """Whether driving ``driven_m`` and then ``way_on_m`` exceeds (1 + budget) x ``best_m``."""
    return math.isfinite(best_m) and driven_m + way_on_m > (1.0 + budget) * best_m


def polyline_or_none(route) -> tuple[np.ndarray | None, str]:
    """Return an offered route as (M, 2) via points, or None and why it is not a route."""
    if route is None:
        return None, ''
    route = np.asarray(route, dtype=float).reshape(-1, 2)
    if len(route) < 2 or not np.all(np.isfinite(route)):
        return None, (f'ignoring an evolved route of {len(route)} points that is not a finite '
                      'polyline')
    return route, ''


def refusal(route: np.ndarray, xy, sensed: SensedMap, clearance: Clearance, mode: Mode) -> str:
    """Return why the planner cannot drive a route from ``xy``, '' if it can."""
    offset = float(np.linalg.norm(route[0] - np.asarray(xy, dtype=float)))
    if offset > START_TOLERANCE_M:
        return f'it starts {offset:.2f} m from the robot'
    if not route_is_safe(route, sensed, clearance.radius_m, mode, clearance.check_margin_m):
        return (f'it comes closer than {clearance.check_margin_m:g} m beyond the robot radius '
                f'to a sensed wall, or leaves the map, in {mode.value} mode on the planner\'s map')
    return ''


def samples_in(polyline: np.ndarray, grid: Grid, mask: np.ndarray):
    """Return samples (S, 2) along a polyline (:func:`line_samples`), and which lie in ``mask``."""
    samples = np.vstack([line_samples(a, b, grid.resolution)
                         for a, b in zip(polyline[:-1], polyline[1:])])
    cells = grid.cell_of(samples)
    inside = grid.contains(cells)
    within = np.zeros(len(samples), dtype=bool)
    within[inside] = mask[cells[inside, 0], cells[inside, 1]]
    return samples, within


class RouteFollower:
    """
    The route of one attempt: which route, the stretch to drive next, when to replan.

    Offered the evolved route (or None) before the attempt, it takes it up on the attempt's
    first scan (:meth:`begin`) if the clearance check on the planner's own map passes, and the
    known way otherwise. The navigator then asks for the stretch to track, reports when it is
    reached, and asks on every scan whether a new return blocks the route ahead
    (:meth:`blocked`) and whether a bet has grown too long (:meth:`budget_exceeded`).
    """

    def __init__(self, sensed: SensedMap, clearance: Clearance, proven: ProvenPaths, goal,
                 mode: Mode, explore_budget: float, max_bets: int, joint_rad: float,
                 max_speed_mps: float = 0.5, bets_lost_before: int = 0):
        self.sensed = sensed
        # Bets given up in earlier attempts of this run: after one, no more bets (see begin).
        self.bets_lost_before = bets_lost_before
        self.clearance = clearance
        self.proven = proven
        self.goal = np.asarray(goal, dtype=float)
        self.mode = mode
        self.explore_budget = explore_budget
        self.max_bets = max_bets
        self.joint_rad = joint_rad
        # Driving away from the known way, the distance driven and the way back each grow by
        # up to the speed: between two looks at the budget the sum grows by at most this [m].
        self.budget_slack_m = 2.0 * max_speed_mps * BUDGET_CHECK_S
        self.record = RouteRecord()
        self.route: np.ndarray | None = None
        self.via = 1  # index of the next via point to reach
        self._last = 0  # index of the via point the current stretch ends at
        self._offered: np.ndarray | None = None
        self.pending = False  # an attempt has begun whose route is not taken up yet
        self._unknown_then: np.ndarray | None = None  # the map's unknown cells at take-up
        self._next_budget_check_s = -math.inf

    @property
    def active(self) -> bool:
        """Whether a route is being followed (else the navigator explores)."""
        return self.route is not None

    def offer(self, route: np.ndarray | None):
        """Offer the route for the attempt about to begin (None: the known way, if any)."""
        self._offered = route
        self.pending = route is not None or bool(self.proven)

    # --- taking a route up ----------------------------------------------------------------

    def begin(self, xy, driven) -> list[tuple[str, str]]:
        """Take up the offered route at the attempt's first scan, else the known way."""
        logs: list[tuple[str, str]] = []
        self.pending = False
        route = self._offered
        if route is not None:
            reason = refusal(route, xy, self.sensed, self.clearance, self.mode)
            if reason:
                self.record.refused += 1
                logs.append(('error', f'the evolved route ({len(route)} via points, '
                             f'{path_length(route):.2f} m) is refused: {reason}; a route the '
                             'planner cannot drive is a defect of the optimiser'))
                route = None
        if route is not None and self.proven and self._no_more_bets() \
                and route_kind(self._unknown_m(route)) is RouteKind.BET:
            logs.append(('info', f'the evolved route ({path_length(route):.2f} m) bets on unseen '
                         f'space, and {self.bets_lost_before} bet(s) of earlier attempts were '
                         'given up: the known way'))
            route = None
        if route is not None and self.proven:
            known = self.known_route(xy, driven)
            if known is not None and not self._better_than(route, known):
                logs.append(('info', f'the evolved route ({path_length(route):.2f} m) is no '
                             f'better than the known way ({path_length(known):.2f} m)'))
                self._take(known, xy, 'the known way (shorter than the evolved route)', logs,
                           RouteKind.PROVEN)
                return logs
        if route is not None:
            self._take(route, xy, 'the evolved route', logs)
        elif self.proven:
            self._take_known(xy, driven, 'no usable evolved route', logs)
        return logs

    def _unknown_m(self, route: np.ndarray) -> float:
        model = route_model(self.sensed, self.clearance, Mode.EXPLORE, route[0], route[-1])
        return model.figures(route)['unknown_m']

    def _take(self, route: np.ndarray, xy, what: str, logs: list,
              kind: RouteKind | None = None):
        """Follow ``route`` from ``xy``; its kind by the unseen space it crosses, unless given."""
        route = np.array(route, dtype=float)
        route[0] = np.asarray(xy, dtype=float)  # within START_TOLERANCE_M, or planned from here
        unknown = self._unknown_m(route)
        kind = kind or route_kind(unknown)
        if kind is RouteKind.BET:
            self.record.bets += 1
        self.record.kind = kind
        self.route, self.via, self._last = route, 1, 0
        self._unknown_then = self.sensed.unknown.copy()
        logs.append(('info', f'following {what}: a {kind.value} route, {len(route)} via points, '
                     f'{path_length(route):.2f} m, {unknown:.2f} m of it unseen'))

    def _take_known(self, xy, driven, why: str, logs: list) -> bool:
        way = self.known_route(xy, driven)
        if way is None:
            self._explore(f'{why}, and no known way to the goal: exploring', logs)
            return False
        self._take(way, xy, f'the known way ({why})', logs, RouteKind.PROVEN)
        return True

    def drop(self, xy, why: str) -> list[tuple[str, str]]:
        """Follow the route no further from ``xy``: the navigator explores on (a replan)."""
        logs: list[tuple[str, str]] = []
        self.record.replans += 1
        self.record.replanned_at.append((float(xy[0]), float(xy[1])))
        if self.record.kind is RouteKind.BET:
            self.record.abandon_bet(xy)
        self._explore(why, logs)
        return logs

    def _explore(self, why: str, logs: list):
        """Follow no route: the navigator explores."""
        self.route, self.record.kind = None, None
        logs.append(('warn', why))

    def known_route(self, xy, driven) -> np.ndarray | None:
        """Return the shorter of the known way and a route through sensed free space."""
        ways = [map_route(self.sensed, self.clearance, xy, self.goal, Mode.CONSERVATIVE)]
        if self.proven:
            ways.append(known_way(self.sensed, self.clearance, xy, self.goal, self.proven.paths,
                                  driven))
        ways = [w for w in ways if w is not None]
        return min(ways, key=path_length) if ways else None

    # --- driving it -----------------------------------------------------------------------

    def stretch(self, xy) -> np.ndarray:
        """Return the polyline to track next: from ``xy`` through the next stretch."""
        points, self._last = stretch_from(xy, self.route, self.via, self.joint_rad)
        return points

    def reached(self, xy) -> bool:
        """Whether the current stretch's end is reached; if so the next one begins."""
        if np.linalg.norm(self.route[self._last] - np.asarray(xy, float)) > JOINT_TOLERANCE_M:
            return False
        self.via = min(self._last + 1, len(self.route) - 1)
        return True

    def ahead(self, xy) -> np.ndarray:
        """Return the route still to drive: from ``xy`` on, past the via points passed."""
        xy = np.asarray(xy, dtype=float)
        index, _, _ = project_onto_path(xy, self.route, max(self.via - 1, 0))
        return np.vstack([xy, self.route[max(index + 1, self.via):]])

    def blocked(self, view, xy) -> bool:
        """
        Whether a return of this scan blocks the route ahead.

        Blocked by contact anywhere (:meth:`ehpf_ros.planning.navigator.ScanView.blocks`), and
        within the hard margin where the route crossed space that was unseen when it was taken up:
        the rest of it was checked on the map already. Only what stands blocks it: the map a
        route is replanned on keeps nothing of what moves, so a disc crossing the route is waited
        for (:mod:`ehpf_ros.planning.safety`), not planned round.
        """
        ahead = self.ahead(xy)
        if view.blocks(ahead, standing=True):
            return True
        samples, unseen = samples_in(ahead, self.sensed.grid, self._unknown_then)
        if not unseen.any():
            return False
        limit = self.clearance.radius_m + self.clearance.hard_margin_m
        return bool(np.any(view.hit_distance(samples[unseen], standing=True) < limit))

    def budget_exceeded(self, xy, driven_m: float, driven, stamp_s: float):
        """Return the known way if a bet has grown beyond its budget now, else None."""
        if self.record.kind is not RouteKind.BET or not self.proven \
                or stamp_s < self._next_budget_check_s:
            return None
        self._next_budget_check_s = stamp_s + BUDGET_CHECK_S
        way = self.known_route(xy, driven)
        if way is None:
            return None
        # Over when the way back and on would be by the next look, and when the bet itself
        # cannot pay off any more.
        driven_m += self.budget_slack_m
        best = self.proven.best_length_m
        if over_budget(driven_m, path_length(way), best, self.explore_budget) or \
                over_budget(driven_m, path_length(self.ahead(xy)), best, self.explore_budget):
            return way
        return None

    def abandon(self, xy, way: np.ndarray) -> list[tuple[str, str]]:
        """Give the bet up for the known way ``way`` from ``xy``."""
        logs: list[tuple[str, str]] = []
        self.record.abandon_bet(xy)
        self._take(way, xy, 'the known way (the bet on unseen space went over its budget)',
                   logs, RouteKind.PROVEN)
        return logs

    def replan(self, xy, driven_m: float, driven, why: str) -> list[tuple[str, str]]:
        """
        Replace a route that is blocked or led nowhere: the known way, or a new bet.

        A new bet (EXPLORE only, before any bet of this attempt was abandoned and fewer than
        ``max_bets`` taken) is taken when, driven after what has been driven, it stays within
        the budget and costs less than the known way (its unseen metres priced as the
        optimiser prices them); otherwise the known way, and without one, exploring.
        """
        logs: list[tuple[str, str]] = []
        self.record.replans += 1
        self.record.replanned_at.append((float(xy[0]), float(xy[1])))
        known = self.known_route(xy, driven)
        if self.mode is Mode.EXPLORE and not self.record.bets_abandoned \
                and self.record.bets < self.max_bets and not self._no_more_bets():
            bet = map_route(self.sensed, self.clearance, xy, self.goal, Mode.EXPLORE)
            if bet is not None and self._worth_it(bet, known, driven_m):
                self._take(bet, xy, f'a route replanned on the map ({why})', logs)
                return logs
        if self.record.kind is RouteKind.BET:  # the bet ends here, for what is known
            self.record.abandon_bet(xy)
        if known is None:
            self._explore(f'{why}, and the map leaves no route: exploring', logs)
        else:
            self._take(known, xy, f'the known way ({why})', logs, RouteKind.PROVEN)
        return logs

    def _no_more_bets(self) -> bool:
        """
        Whether a bet given up in an earlier attempt of this run rules out further bets.

        A bet is given up where the unseen space turned out longer than hoped; the next
        evolved route would bet again on what is still unseen next to it, and lose the same
        way. Once lost, the run keeps to what it knows, which never backslides.
        """
        return self.bets_lost_before >= MAX_LOST_BETS

    def _better_than(self, route: np.ndarray, known: np.ndarray) -> bool:
        """
        Whether an offered route beats the known way from the start.

        The optimiser plans at the hard margin, where a driven path that passed closer may be
        no route at all, so its best can be longer than the way already driven: a route over
        known space must be shorter, a bet worth its price (:meth:`_worth_it`).
        """
        route = np.array(route, dtype=float)
        route[0] = known[0]
        if route_kind(self._unknown_m(route)) is RouteKind.PROVEN:
            return path_length(route) < path_length(known) - MIN_GAIN_M
        return self._worth_it(route, known, 0.0)

    def _worth_it(self, bet: np.ndarray, known: np.ndarray | None, driven_m: float) -> bool:
        if known is None:
            return True
        # Judged at the margin it was accepted at (refusal): this map may hold a wall a scan
        # nearer than the optimiser's did, and a route that passes the check is no wall's way.
        accepted = replace(self.clearance, hard_margin_m=self.clearance.check_margin_m)
        model = route_model(self.sensed, accepted, Mode.EXPLORE, bet[0], bet[-1])
        if over_budget(driven_m, path_length(bet), self.proven.best_length_m,
                       self.explore_budget):
            return False
        return model.figures(bet)['cost'] < path_length(known) - MIN_GAIN_M
