"""
One clearance model for the planner and the optimiser: how close the disk may come to walls.

Both nodes build the same kind of map from the same scans
(:class:`ehpf_ros.learning.sensed_map.SensedMap`) and judge a route on it with the same function
(:func:`ehpf_ros.learning.routes.route_is_safe` at
:attr:`Clearance.check_margin_m`), so that a route the optimiser publishes is one the planner
drives, and one the planner refuses is a defect that it reports.

Margins beyond the robot radius:

- ``margin_m``: what the local fields of the first attempt keep from sensed walls (the local
  C-space is inflated by it, measured from the returns themselves);
- ``route_margin_m``: what a route prefers (closer costs extra);
- ``hard_margin_m``: no route the optimiser evolves, and no route the planner replans on its
  map, comes closer (its cells are forbidden);
- ``check_margin_m``: every route published or accepted is checked against this, a little
  below the hard margin, so that two maps that differ by a scan do not refuse each other's
  routes at the hard limit.

A route is measured from each of its sample points to the nearest return the scans left in an
occupied cell (:meth:`ehpf_ros.learning.sensed_map.SensedMap.distance_at`), as the local fields
are, so that a narrow way the first attempt drives at the hard margin is one the optimiser can
evolve a route through. A larger hard margin would keep routes further off what the scans
showed, but it shuts the 0.65 m gaps a 0.2 m robot drives through in attempt 1 (two_walls):
0.06 m keeps them open, and the preferred margin keeps routes away from walls wherever there is
room.
"""

from __future__ import annotations

from dataclasses import dataclass

WALL_MARGIN_M = 0.10  # [m] local fields keep it from the sensed returns
ROUTE_MARGIN_M = 0.10  # [m] routes prefer it (closer costs extra)
HARD_MARGIN_M = 0.06  # [m] no route comes closer than this beyond the radius (map cells)
CHECK_MARGIN_M = 0.05  # [m] every published or accepted route is checked at this


@dataclass(frozen=True)
class Clearance:
    """The robot radius and the three margins beyond it (module docstring), all in metres."""

    radius_m: float
    margin_m: float = WALL_MARGIN_M
    hard_margin_m: float = HARD_MARGIN_M
    route_margin_m: float = ROUTE_MARGIN_M
    check_margin_m: float = CHECK_MARGIN_M

    def __post_init__(self):
        """Refuse margins out of order: checking must never be stricter than planning."""
        if not self.radius_m > 0.0:
            raise ValueError(f'robot radius {self.radius_m} m: must be positive')
        if not 0.0 <= self.check_margin_m <= self.hard_margin_m:
            raise ValueError(f'check margin {self.check_margin_m} m must lie in [0, hard margin '
                             f'{self.hard_margin_m} m]')
        if self.margin_m < 0.0:
            raise ValueError(f'margin {self.margin_m} m must not be negative')
