"""Tests of local_problem.py: REP 117 cleaning, the beam sweep, the local problem of one scan."""

import numpy as np
import pytest

from ehpf_ros.learning.clearance import WALL_MARGIN_M
from ehpf_ros.planning.local_problem import (build_local_problem, FrontierKind, NearPoints,
                                             pose_local_problem, sense_scan)
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.grid import Grid
from ehpf_ros.world.scan import (bridge_invalid, clean_ranges, fill_invalid_returns,
                                 MAX_BRIDGED_INVALID, ScanError, sweep, usable_ranges)

DEGREE = np.pi / 180.0
FULL_CIRCLE = np.arange(360) * DEGREE  # 360 beams, 1 degree apart
RANGE = 1.5  # [m]
RADIUS = 0.2  # [m] robot
HALF_CIRCLE = np.linspace(-90.0, 90.0, 181) * DEGREE  # 181 beams, a 180 degree sensor
THICKNESS = 0.1  # [m] walls


def scan(walls, origin=(0.0, 0.0), angles=FULL_CIRCLE, yaw=0.0, range_m=RANGE):
    """Return analytic ranges of the beams (body angles, heading ``yaw``) against wall lines."""
    geometry = WallGeometry.of(np.asarray(walls, float).reshape(-1, 4), THICKNESS / 2)
    return cast_rays(np.asarray(origin, float), np.asarray(angles) + yaw, geometry, range_m)


def square_grid(half_width_m=2.0, resolution=0.05):
    """Return an all-free grid centred on the origin."""
    return Grid.covering((-half_width_m, -half_width_m, half_width_m, half_width_m), resolution)


def distance_from_origin(grid):
    """Return the distance [m] of every cell centre from the origin."""
    c = grid.centres()
    return np.hypot(c[..., 0], c[..., 1])


def test_clean_ranges_follows_rep_117():
    """NaN, negative and too-short readings are invalid; inf and too-long ones are no return."""
    raw = np.array([np.nan, -1.0, 0.01, 0.5, 1.5, 7.0, np.inf, -np.inf])
    cleaned = clean_ranges(raw, range_min=0.05, range_max=1.5)
    assert np.isnan(cleaned[[0, 1, 2, 7]]).all()
    assert cleaned[3] == 0.5
    assert np.isposinf(cleaned[[4, 5, 6]]).all()


def test_inf_beams_sweep_exactly_to_the_range():
    """With no return at all, the swept cells are the cells whose centre is within the range."""
    grid = square_grid()
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, np.full(360, np.inf), RANGE)
    d = distance_from_origin(grid)
    assert swept.hits.shape == (0, 2)
    assert swept.free.sum() == (d < RANGE).sum() == 2828
    assert not (swept.free & (d >= RANGE)).any()


def test_nan_beams_sweep_nothing():
    """Invalid beams leave their wedges unknown, apart from the sensor's own cell."""
    grid = square_grid()
    ranges = np.full(360, np.inf)
    ranges[80:101] = np.nan  # beams 80..100 degrees invalid
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    c = grid.centres()
    theta = np.degrees(np.arctan2(c[..., 1], c[..., 0]))
    d = distance_from_origin(grid)
    between = (theta > 79.0) & (theta < 101.0) & (d > 0.1)
    assert not (swept.free & between).any()
    assert (swept.free & (d < 1.4) & ~between).sum() > 2000


def test_a_short_run_of_nan_beams_sweeps_as_its_neighbours_suggest():
    """Open space: a few invalid beams sweep to the range, a run one beam longer nothing."""
    grid = square_grid()
    c = grid.centres()
    theta = np.degrees(np.arctan2(c[..., 1], c[..., 0]))
    d = distance_from_origin(grid)
    for length, swept_there in ((1, True), (MAX_BRIDGED_INVALID, True),
                                (MAX_BRIDGED_INVALID + 1, False)):
        ranges = np.full(360, np.inf)
        ranges[45:45 + length] = np.nan
        swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
        inside = (theta > 44.2) & (theta < 44.8 + length) & (d > 0.3) & (d < RANGE - 0.05)
        assert inside.sum() >= 5
        if swept_there:
            assert swept.free[inside].all(), length
        else:
            assert not swept.free[inside].any(), length
        assert swept.hits.shape == (0, 2)  # an invalid beam is never a return


def test_a_bridged_run_beside_a_wall_adds_no_return_and_stops_at_the_wall():
    """Invalid beams between a wall's end and open space sweep no farther than the wall."""
    grid = square_grid()
    ranges = scan([[1.0, 0.5, 1.0, 2.0]])  # a wall on the right, its lower end at 28 degrees
    end = int(np.flatnonzero(np.isfinite(ranges[:90]))[0])  # the lowest beam that hits it
    run = np.arange(end - 3, end)  # three beams just below the end, which saw nothing
    assert np.isinf(ranges[run]).all()
    ranges[run] = np.nan
    bridged, source = bridge_invalid(FULL_CIRCLE, ranges)
    assert bridged[run] == pytest.approx([ranges[end]] * 3)  # the shorter neighbour: the wall
    assert (source[run] == end).all()
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    assert len(swept.hits) == np.isfinite(ranges).sum()  # no return made up
    c = grid.centres()
    theta = np.degrees(np.arctan2(c[..., 1], c[..., 0]))
    d = distance_from_origin(grid)
    beyond = (theta > end - 3.8) & (theta < end - 0.2) & (d > ranges[end] + 0.05) \
        & (d < RANGE - 0.05)
    assert beyond.sum() > 5 and not swept.free[beyond].any()
    in_front = (theta > end - 3.8) & (theta < end - 0.2) & (d > 0.2) & (d < ranges[end] - 0.1)
    assert swept.free[in_front].all()
    # The free arc below ends at the bridged run, with the wall's lowest return as its end.
    problem = build_local_problem((0.0, 0.0, 0.0), FULL_CIRCLE, ranges, RANGE, 2 * np.pi, RADIUS)
    ends = np.vstack([a.obstacle_ends for a in problem.arcs if a.kind is FrontierKind.RIM])
    lowest = ranges[end] * np.array([np.cos(end * DEGREE), np.sin(end * DEGREE)])
    assert np.min(np.linalg.norm(ends - lowest, axis=1)) < 1e-9


def test_fill_puts_a_run_of_nan_returns_on_the_wall_they_hit():
    """Invalid beams between two close returns of one wall get that wall's ranges."""
    ranges = scan([[1.0, -2.0, 1.0, 2.0]])
    dropped = ranges.copy()
    dropped[[3, 10, 11, 12, 20, 21, 22, 23, 24, 25]] = np.nan
    filled = fill_invalid_returns(FULL_CIRCLE, dropped, max_gap_m=2 * RADIUS)
    assert filled[[3, 10, 11, 12, 20, 21, 22, 23, 24, 25]] == pytest.approx(
        ranges[[3, 10, 11, 12, 20, 21, 22, 23, 24, 25]], abs=1e-9)
    # Beyond the longest bridged run, or with no return on one side, they stay invalid.
    long_run = ranges.copy()
    run = slice(30, 31 + MAX_BRIDGED_INVALID)
    long_run[run] = np.nan
    assert np.isnan(fill_invalid_returns(FULL_CIRCLE, long_run, 2 * RADIUS)[run]).all()
    open_side = ranges.copy()
    edge = int(np.flatnonzero(np.isfinite(ranges[:90]))[-1])  # the wall's last return
    open_side[edge - 1:edge + 1] = np.nan  # the next beam saw nothing
    filled = fill_invalid_returns(FULL_CIRCLE, open_side, 2 * RADIUS)
    assert np.isnan(filled[edge - 1:edge + 1]).all()


def test_fill_leaves_a_gap_the_robot_fits_through_open():
    """Invalid beams across a door wider than the robot's diameter are not made a wall."""
    walls = [[1.0, -2.0, 1.0, -0.25], [1.0, 0.25, 1.0, 2.0]]  # a 0.4 m opening (surfaces)
    ranges = scan(walls)
    opening = [i for i in range(-12, 13) if np.isinf(ranges[i])]
    assert len(opening) >= 5
    dropped = ranges.copy()
    dropped[[i % 360 for i in opening]] = np.nan
    filled = fill_invalid_returns(FULL_CIRCLE, dropped, max_gap_m=2 * RADIUS)
    assert np.isnan(filled[[i % 360 for i in opening]]).all()
    narrow = scan([[1.0, -2.0, 1.0, -0.1], [1.0, 0.1, 1.0, 2.0]])  # 0.1 m between surfaces
    gap = [i % 360 for i in range(-12, 13) if np.isinf(narrow[i])]
    narrow[gap] = np.nan
    assert np.isfinite(fill_invalid_returns(FULL_CIRCLE, narrow, 2 * RADIUS)[gap]).all()


def test_usable_ranges_cut_at_the_shorter_range_clean_and_fill():
    """The scan's or the sensor's range, whichever is shorter; REP 117; short gaps filled."""
    ranges = scan([[1.0, -2.0, 1.0, 2.0]])  # a wall 1 m ahead, seen within RANGE
    dropped = ranges.copy()
    dropped[[3, 4]] = np.nan
    dropped[5] = -np.inf  # REP 117: too close to measure, so invalid like NaN
    used, cut, _ = usable_ranges(FULL_CIRCLE, dropped, (0.02, 10.0), RANGE, 2 * RADIUS)
    assert cut == RANGE
    assert used[[3, 4, 5]] == pytest.approx(ranges[[3, 4, 5]], abs=1e-9)
    used, cut, _ = usable_ranges(FULL_CIRCLE, ranges, (0.02, 1.01), RANGE, 2 * RADIUS)
    assert cut == 1.01
    assert np.isposinf(used[ranges > 1.01]).all() and (used[ranges <= 1.01] <= 1.01).all()


@pytest.mark.parametrize('dropout', [0.1, 0.3])
def test_lost_beams_still_leave_the_free_space_and_a_frontier(dropout):
    """Seeded random invalid beams: each scan keeps its arcs and 90 % of the reachable cells."""
    walls = [[0.9, -0.8, 0.9, 1.2], [-1.2, -0.6, 0.2, -1.0]]
    clean = problem_of(walls)
    ranges = scan(walls)
    rng = np.random.default_rng(7)
    for _ in range(20):
        lost = ranges.copy()
        lost[rng.random(360) < dropout] = np.nan
        problem = build_local_problem((0.0, 0.0, 0.0), FULL_CIRCLE, lost, RANGE, 2 * np.pi,
                                      RADIUS)
        rims = [a for a in problem.arcs if a.kind is FrontierKind.RIM]
        assert rims
        assert problem.reachable.sum() >= 0.9 * clean.reachable.sum()
        points = sum(len(a.points) for a in rims)
        assert points >= 0.9 * sum(len(a.points) for a in clean.arcs
                                   if a.kind is FrontierKind.RIM)


def test_cells_behind_a_hit_are_not_swept():
    """A wall across the beams: nothing at or behind it is free, the space in front is."""
    grid = square_grid()
    ranges = scan([[1.0, -2.0, 1.0, 2.0]])  # surface at x = 0.95
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    c = grid.centres()
    assert not (swept.free & (c[..., 0] > 0.95)).any()
    front = (c[..., 0] > 0.0) & (c[..., 0] < 0.9) & (np.abs(c[..., 1]) < 0.5)
    assert swept.free[front].all()
    assert np.allclose(swept.hits[:, 0], 0.95)
    assert len(swept.hits) == np.isfinite(ranges).sum()


def test_a_wall_seen_end_on_leaves_the_cells_beside_it_unswept():
    """Only the thin end face returns; the cells along the wall's flanks stay unknown."""
    grid = square_grid()
    ranges = scan([[0.5, 0.0, 1.3, 0.0]])  # round end face reaching to x = 0.45
    assert np.isfinite(ranges).sum() == 11  # beams -5 .. +5 degrees hit the round end
    swept = sweep(grid, (0.0, 0.0), FULL_CIRCLE, ranges, RANGE)
    c = grid.centres()
    # Cells touching the flanks from 0.35 m past the end face on, where the beams that graze
    # the round end have diverged from the wall.
    beside = (c[..., 0] > 0.8) & (c[..., 0] < 1.3) & (np.abs(c[..., 1]) < 0.1)
    assert beside.sum() == 40
    assert not swept.free[beside].any()
    # Farther out sideways the beams that passed the wall did sweep.
    clear = (c[..., 0] > 0.5) & (c[..., 0] < 1.3) & (np.abs(c[..., 1]) > 0.2) \
        & (np.abs(c[..., 1]) < 0.4)
    assert swept.free[clear].all()


def test_wedges_between_sparse_beams_are_swept_to_the_shorter_range():
    """With 181 beams over 180 degrees, a hit shortens both wedges on its sides."""
    grid = square_grid(3.2)
    angles = np.linspace(-90.0, 90.0, 181) * DEGREE
    ranges = np.full(181, np.inf)
    ranges[90] = 1.0  # straight ahead
    swept = sweep(grid, (0.0, 0.0), angles, ranges, 3.0)
    c = grid.centres()
    theta = np.degrees(np.arctan2(c[..., 1], c[..., 0]))
    d = distance_from_origin(grid)
    assert not (swept.free & (np.abs(theta) < 1.0) & (d > 1.0)).any()
    assert swept.free[(np.abs(theta) > 1.2) & (np.abs(theta) < 80) & (d < 2.9)].all()
    assert not (swept.free & (c[..., 0] < -0.05)).any()  # behind a 180 degree sensor


def test_malformed_scans_raise_scan_error():
    """Empty scans and ranges whose length disagrees with the angles raise ScanError."""
    grid = square_grid()
    with pytest.raises(ScanError):
        sweep(grid, (0.0, 0.0), np.array([]), np.array([]), RANGE)
    with pytest.raises(ScanError):
        sweep(grid, (0.0, 0.0), FULL_CIRCLE, np.full(359, np.inf), RANGE)


def problem_of(walls, pose=(0.0, 0.0, 0.0), angles=FULL_CIRCLE, fov=2.0 * np.pi, **kwargs):
    """Return the local problem of an analytic scan at ``pose`` among ``walls``."""
    ranges = scan(walls, pose[:2], angles, pose[2]) if len(walls) else np.full(len(angles),
                                                                               np.inf)
    return build_local_problem(pose, angles, ranges, RANGE, fov, RADIUS, **kwargs)


def test_open_disc_is_one_rim_arc_without_obstacle_ends():
    """All beams free: one arc over every beam, its positions on the usable circle, no ends."""
    problem = problem_of([])
    assert len(problem.arcs) == 1
    arc = problem.arcs[0]
    assert arc.kind is FrontierKind.RIM and arc.obstacle_ends.shape == (0, 2)
    assert len(arc.points) == 360
    radii = np.linalg.norm(arc.points, axis=1)
    assert np.allclose(radii, problem.usable_radius_m)
    assert problem.usable_radius_m == pytest.approx(RANGE - RADIUS - WALL_MARGIN_M - 1.5 * 0.05)
    # Free space is the disc shrunk so that the disk fits: no free cell centre beyond it.
    centres = problem.grid.centres()[problem.grid.free]
    assert np.linalg.norm(centres, axis=1).max() <= RANGE - problem.clearance_m + 1e-9
    assert problem.grid.free[problem.robot_cell] and not problem.robot_freed
    assert problem.reachable.sum() == problem.grid.free.sum()


def test_free_cells_keep_the_clearance_from_every_hit():
    """A wall across the view: every free cell centre lies beyond radius + margin of the hits."""
    problem = problem_of([[0.8, -1.0, 0.8, 0.6]])
    centres = problem.grid.centres()[problem.grid.free]
    d = np.linalg.norm(centres[:, None, :] - problem.hits[None, :, :], axis=-1).min(axis=1)
    assert d.min() > problem.clearance_m
    assert not (problem.grid.free & problem.obstacles).any()
    rims = [arc for arc in problem.arcs if arc.kind is FrontierKind.RIM]
    assert len(rims) == 1
    # The free run is bounded on both sides by returns from the wall's ends.
    ends = rims[0].obstacle_ends
    assert ends.shape == (2, 2)
    assert np.allclose(ends[:, 0], 0.75, atol=0.06)
    assert sorted(np.linalg.norm(ends, axis=1)) == pytest.approx([1.0, 1.25], abs=0.05)


def test_half_disc_sensor_has_no_free_space_behind_it():
    """A 180 degree sensor: free space and frontier lie ahead; the diameter is no frontier."""
    problem = problem_of([], pose=(2.0, 1.0, np.pi / 2), angles=HALF_CIRCLE, fov=np.pi)
    centres = problem.grid.centres()[problem.grid.free]
    behind = centres[:, 1] - 1.0  # the robot looks along +y
    assert behind.min() >= -RADIUS - 1e-9  # only its own disk lies behind the diameter
    assert len(problem.arcs) == 1
    arc = problem.arcs[0]
    assert arc.obstacle_ends.shape == (0, 2)  # the run ends at the field of view, not a wall
    assert arc.beams == (0, 180)
    assert (arc.points[:, 1] - 1.0).min() > -0.05


def test_a_robot_brushing_a_wall_gets_a_channel_out():
    """Within the clearance of a wall the robot cell is freed and joined to the free space."""
    problem = problem_of([[0.3, -2.0, 0.3, 2.0]])  # surface 0.25 m from the centre
    assert problem.robot_freed
    assert problem.grid.free[problem.robot_cell]
    assert problem.reachable.sum() > 500
    assert len(problem.arcs) >= 1


def test_a_shadow_arc_faces_the_space_behind_a_wall_end():
    """Past the end of a wall the unknown shadow inside the range gets a frontier arc."""
    wall = [[0.6, -0.3, 0.6, -3.0]]  # its top end right of the robot, the shadow behind it
    problem = problem_of(wall)
    shadows = [arc for arc in problem.arcs if arc.kind is FrontierKind.SHADOW]
    assert len(shadows) == 1
    arc = shadows[0]
    assert arc.beams == (-1, -1)
    assert np.linalg.norm(arc.obstacle_ends[0] - (0.6, -0.25)) < 0.1  # the wall's end
    assert problem.is_reachable(arc.points).all()
    assert (arc.points[:, 0] > 0.6).all()  # beyond the wall's line, beside the shadow
    assert not [a for a in problem_of(wall, shadow_frontiers=False).arcs
                if a.kind is FrontierKind.SHADOW]


def test_bad_scans_raise_scan_error():
    """All-NaN scans, wrong lengths, empty scans and NaN poses raise ScanError; all-inf is fine."""
    with pytest.raises(ScanError, match='all NaN'):
        build_local_problem((0, 0, 0), FULL_CIRCLE, np.full(360, np.nan), RANGE, 2 * np.pi,
                            RADIUS)
    with pytest.raises(ScanError, match='359 ranges for 360'):
        build_local_problem((0, 0, 0), FULL_CIRCLE, np.ones(359), RANGE, 2 * np.pi, RADIUS)
    with pytest.raises(ScanError, match='no beams'):
        build_local_problem((0, 0, 0), [], [], RANGE, 2 * np.pi, RADIUS)
    with pytest.raises(ScanError, match='not finite'):
        build_local_problem((np.nan, 0, 0), FULL_CIRCLE, np.ones(360), RANGE, 2 * np.pi, RADIUS)
    with pytest.raises(ScanError, match='all NaN'):  # negative readings are invalid too
        build_local_problem((0, 0, 0), FULL_CIRCLE, np.full(360, -1.0), RANGE, 2 * np.pi,
                            RADIUS)
    open_disc = build_local_problem((0, 0, 0), FULL_CIRCLE, np.full(360, np.inf), RANGE,
                                    2 * np.pi, RADIUS)
    assert len(open_disc.arcs) == 1


def recall_of(occupied_where):
    """Return a recall (build_local_problem) that saw every point free but those it marks."""
    def recall(points):
        occupied = occupied_where(np.asarray(points, dtype=float))
        return ~occupied, occupied
    return recall


def test_earlier_scans_fill_in_behind_a_narrow_view():
    """A 180 degree scan facing east sees nothing west; earlier scans that did are recalled."""
    half = np.radians(np.arange(-90.0, 90.5, 1.0))
    open_east = np.full(len(half), np.inf)
    west = np.array([[-1.0, 0.0], [-0.8, 0.6]])
    alone = build_local_problem((0.0, 0.0, 0.0), half, open_east, RANGE, np.pi, RADIUS)
    assert not alone.is_reachable(west).any()
    seen = build_local_problem((0.0, 0.0, 0.0), half, open_east, RANGE, np.pi, RADIUS,
                               recall=recall_of(lambda p: np.zeros(len(p), dtype=bool)))
    assert seen.is_reachable(west).all()
    # A wall seen earlier at x = -0.6: kept clear of by the clearance, and not passed.
    walled = build_local_problem((0.0, 0.0, 0.0), half, open_east, RANGE, np.pi, RADIUS,
                                 recall=recall_of(lambda p: np.abs(p[:, 0] + 0.6) < 0.03))
    assert not walled.is_reachable(np.vstack([west, [[-0.6 + RADIUS, 0.0]]])).any()
    assert walled.is_reachable(np.array([[-0.6 + walled.clearance_m + 0.1, 0.0]])).all()
    # Where this scan looked, it alone counts: a wall recalled there is not in the problem.
    ahead = build_local_problem((0.0, 0.0, 0.0), half, open_east, RANGE, np.pi, RADIUS,
                                recall=recall_of(lambda p: np.abs(p[:, 0] - 0.6) < 0.03))
    assert ahead.is_reachable(np.array([[1.0, 0.0]])).all()


def test_earlier_scans_fill_in_beside_a_long_run_of_invalid_beams():
    """Twenty lost beams leave a wedge unknown; cells earlier scans saw free count as sensed."""
    ranges = np.full(360, np.inf)
    ranges[80:100] = np.nan  # about +90 degrees: north
    north = np.array([[0.0, 1.2]])
    alone = build_local_problem((0.0, 0.0, 0.0), FULL_CIRCLE, ranges, RANGE, 2 * np.pi, RADIUS)
    assert not alone.is_reachable(north).any()
    seen = build_local_problem((0.0, 0.0, 0.0), FULL_CIRCLE, ranges, RANGE, 2 * np.pi, RADIUS,
                               recall=recall_of(lambda p: np.zeros(len(p), dtype=bool)))
    assert seen.is_reachable(north).all()


def test_a_band_of_clearance_narrower_than_a_cell_shows_across_the_cells():
    """
    NearPoints.covering keeps a gap open wherever it leaves clearance, if not at a cell centre.

    Two walls of points 2 (c + 1 cm) apart, the 2 cm band of clearance c between them centred on
    a cell boundary: no cell centre lies in the band, so every row is shut judged at the
    centres (within), while covering leaves a cell open in every row. With the walls 2 (c -
    0.5 cm) apart there is no band, and covering shuts every row too. It never blocks a cell
    that within does not.
    """
    grid = square_grid(1.0)  # cell boundaries at multiples of 5 cm, x = 0 among them
    ys = np.arange(-1.0, 1.0, 0.005)
    clearance = 0.26
    among = np.ones(grid.shape, dtype=bool)
    inner = np.abs(grid.centres()[..., 1]) < 0.8  # rows away from the walls' ends

    def walls(half_gap_m):
        return NearPoints(grid, np.vstack([np.column_stack([np.full_like(ys, side * half_gap_m),
                                                            ys]) for side in (-1, 1)]))

    def open_rows(blocked, half_gap_m):
        between = np.abs(grid.centres()[..., 0]) < half_gap_m
        return (between & ~blocked).any(axis=1)[inner[:, 0]]

    gap = walls(clearance + 0.01)
    shut, partly = gap.within(clearance, among), gap.covering(clearance, among)
    assert not open_rows(shut, clearance + 0.01).any()
    assert open_rows(partly, clearance + 0.01).all()
    assert not (partly & ~shut).any()
    assert not open_rows(walls(clearance - 0.005).covering(clearance, among),
                         clearance - 0.005).any()


@pytest.mark.parametrize('beams', [360, 1440])
def test_partial_cells_open_a_narrow_corridor_only_where_the_beams_are_dense(beams):
    """
    pose_local_problem(partial_cells=True): cells judged across only within the dense range.

    A corridor 2 (c + 1 cm) wide (c = r + 6 cm), its band of clearance on a cell boundary, runs
    from 0.5 to 1.6 m ahead of the robot. Judged at cell centres it is shut. Judged across cells
    it opens as far as the beams lie closer together than a third of a cell: 0.95 m ahead with
    360 beams (a degree apart), all of it with 1440.
    """
    margin = 0.06
    half = RADIUS + margin + 0.01 + THICKNESS / 2  # the walls' centre lines
    walls = [[-half, -0.5, -half, 0.6], [half, -0.5, half, 0.6]]
    angles = np.arange(beams) * (2 * np.pi / beams)
    pose = (0.0, -1.0, 0.0)
    sensed = sense_scan(pose, angles, scan(walls, pose[:2], angles, range_m=2.0), 2.0,
                        2 * np.pi, RADIUS)
    inside = np.column_stack([np.zeros(4), [-0.4, -0.2, 0.2, 0.4]])  # 0.6 to 1.4 m ahead
    assert not pose_local_problem(sensed, margin).is_reachable(inside).any()
    opened = pose_local_problem(sensed, margin, partial_cells=True).is_reachable(inside)
    dense_m = 0.05 / (3 * 2 * np.pi / beams)
    assert list(opened) == list(inside[:, 1] + 1.0 <= dense_m)
    assert opened.all() == (beams == 1440)
