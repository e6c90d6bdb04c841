"""Returns of what moves are told apart by scan-to-scan motion and left out of the map."""

import numpy as np
import pytest

from ehpf_ros.learning.moving_returns import MAX_AGE_S, MIN_AGE_S, MovingReturns, THROUGH_M
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import parse_world
from ehpf_ros.world.scan import usable_ranges

SCAN_PERIOD_S = 0.1  # [s]
DISC_RADIUS_M = 0.2  # [m]


def make_world(walls):
    """Return a 6 m x 6 m test world with a 360-beam, 3 m sensor."""
    return parse_world({
        'name': 'test', 'bounds': [0.0, 0.0, 6.0, 6.0], 'wall_thickness': 0.1,
        'walls': [list(w) for w in walls], 'robot': {'radius': 0.2},
        'start': [1.0, 1.0, 0.0], 'goal': [5.0, 5.0],
        'sensor': {'range': 3.0, 'fov_deg': 360, 'beams': 360}})


def ranges_from(world, xy, disc_xy=None, extra_walls=(), yaw=0.0):
    """Return world angles and ranges of a scan from ``xy``, with a disc and extra walls."""
    segments = np.vstack([world.segments(include_bounds=True),
                          np.asarray(extra_walls, float).reshape(-1, 4)])
    angles = beam_angles(world.sensor) + yaw
    ranges = cast_rays(np.asarray(xy, float), angles,
                       WallGeometry.of(segments, world.wall_thickness_m / 2),
                       world.sensor.range_m)
    if disc_xy is not None:
        disc = WallGeometry.of(np.array([[*disc_xy, *disc_xy]]), DISC_RADIUS_M)
        ranges = np.minimum(ranges, cast_rays(np.asarray(xy, float), angles, disc,
                                              world.sensor.range_m))
    return angles, ranges


def on_disc(xy, angles, ranges, disc_xy):
    """Return which beams hit the disc at ``disc_xy``."""
    hit = np.isfinite(ranges)
    points = np.asarray(xy) + np.where(hit, ranges, 0.0)[:, None] * np.column_stack(
        [np.cos(angles), np.sin(angles)])
    return hit & (np.hypot(*(points - disc_xy).T) < DISC_RADIUS_M + 1e-6)


def test_a_disc_crossing_in_front_of_a_standing_robot_moves_and_leaves_no_wall():
    world = make_world([(4.5, 1.0, 4.5, 5.0)])
    sensed, robot = SensedMap.for_world(world), np.array([2.0, 3.0])
    range_m = world.sensor.range_m
    share_moving = []
    for k in range(200):  # 20 s: into range from below, past the robot 1.5 m ahead, and out
        t = k * SCAN_PERIOD_S
        disc = np.array([3.5, -0.5 + 0.3 * t])
        angles, ranges = ranges_from(world, robot, disc)
        sensed.add_scan(robot, angles, ranges, range_m, t)
        seen = on_disc(robot, angles, ranges, disc) & (ranges < range_m - THROUGH_M)
        if seen.any():
            share_moving.append(np.mean(sensed.motion.latest[seen]))
            assert not np.any(sensed.motion.latest & (ranges > 2.0)
                              & ~on_disc(robot, angles, ranges, disc))  # the wall stands
    assert len(share_moving) > 100 and min(share_moving) == 1.0
    # Nothing of the disc is left where it passed, not even what it showed at the edge of the
    # range, where no beam could see past it; the wall behind it is mapped.
    kept = sensed.returns.points
    assert not np.any(np.abs(kept[:, 0] - 3.5) < 0.3)
    assert np.count_nonzero(np.abs(kept[:, 0] - 4.45) < 0.03) > 30


def test_a_disc_drawing_back_along_the_beams_moves():
    """Nothing sees through a body that recedes; where it was is seen through instead."""
    world = make_world([])
    motion, robot = MovingReturns(), np.array([1.0, 3.0])
    for k in range(20):  # 2 s, from 0.8 m to 1.4 m ahead at 0.3 m/s
        t = k * SCAN_PERIOD_S
        disc = np.array([1.8 + 0.3 * t, 3.0])
        angles, ranges = ranges_from(world, robot, disc)
        moving = motion.classify(robot, angles, ranges, world.sensor.range_m, t)
        if t >= MIN_AGE_S + SCAN_PERIOD_S:
            assert moving[on_disc(robot, angles, ranges, disc)].all()


def test_driving_past_standing_walls_and_posts_finds_nothing_moving():
    posts = [(3.0, y, 3.0, y + 0.002) for y in (1.5, 2.2, 3.6)]
    world = make_world([(1.0, 4.0, 4.0, 4.6), (4.5, 0.5, 4.5, 3.0)] + posts)
    sensed = SensedMap.for_world(world)
    for k in range(120):  # 0.4 m/s along x, turning slowly: edges, corners, silhouettes
        t = k * SCAN_PERIOD_S
        xy, yaw = (0.5 + 0.04 * k, 2.9 - 0.01 * k), 0.02 * k
        angles, ranges = ranges_from(world, xy, yaw=yaw)
        sensed.add_scan(xy, angles, ranges, world.sensor.range_m, t)
    assert sensed.motion.moved == 0 and sensed.forgotten == 0


def test_a_wall_that_appears_moves_at_first_and_stands_once_it_stayed():
    world = make_world([])
    sensed, robot = SensedMap.for_world(world), (2.0, 3.0)
    door = [(3.0, 2.0, 3.0, 4.0)]
    moving_at = []
    for k in range(30):
        t = k * SCAN_PERIOD_S
        angles, ranges = ranges_from(world, robot, extra_walls=door if t >= 1.0 else ())
        sensed.add_scan(robot, angles, ranges, world.sensor.range_m, t)
        if t >= 1.0:
            moving_at.append(bool(sensed.motion.latest[np.isfinite(ranges)
                                                       & (ranges < 1.5)].all()))
    assert moving_at[0]  # the scan of a moment ago saw through where it stands
    assert not any(moving_at[round((MAX_AGE_S + SCAN_PERIOD_S) / SCAN_PERIOD_S):])
    assert sensed.occupied_distance_at(np.array([[2.95, 3.0]]))[0] < 0.05


def test_a_jump_of_the_sensor_drops_the_references():
    """Between attempts the robot is put back: what was seen through before is no reference."""
    world = make_world([])
    motion = MovingReturns()
    angles, ranges = ranges_from(world, (2.0, 3.0))
    for k in range(10):
        motion.classify((2.0, 3.0), angles, ranges, world.sensor.range_m, k * SCAN_PERIOD_S)
    door = [(3.0, 2.0, 3.0, 4.0)]
    _, walled = ranges_from(world, (2.0, 3.0), extra_walls=door)
    assert motion.classify((2.0, 3.0), angles, walled, world.sensor.range_m, 1.0).any()
    _, elsewhere = ranges_from(world, (1.0, 3.0), extra_walls=door)
    assert not motion.classify((1.0, 3.0), angles, elsewhere, world.sensor.range_m,
                               1.1).any()


def noisy_scan(world, xy, yaw, std, rng):
    """Return a scan with ``std`` [m] of range noise as planners take it, and the noise read."""
    angles, ranges = ranges_from(world, xy, yaw=yaw)
    ranges = np.where(np.isfinite(ranges), ranges + rng.normal(0.0, std, len(ranges)), ranges)
    used, _, noise = usable_ranges(angles - yaw, ranges, (0.0, world.sensor.range_m),
                                   world.sensor.range_m, 0.4)
    return angles, used, noise


@pytest.mark.parametrize('std', [0.02, 0.05])
def test_noisy_ranges_past_standing_walls_move_nothing_once_the_noise_is_allowed_for(std):
    """Noise moves a return across the beams of a wall's end and off a wall seen at a graze."""
    posts = [(3.0, y, 3.0, y + 0.002) for y in (1.5, 2.2, 3.6)]
    world = make_world([(1.0, 4.0, 4.0, 4.6), (4.5, 0.5, 4.5, 3.0)] + posts)
    moved = {}
    for allowed in (False, True):
        sensed, rng = SensedMap.for_world(world), np.random.default_rng(4)
        for k in range(60):  # as in the test above, while 0.3 m or more from every wall
            t = k * SCAN_PERIOD_S
            xy, yaw = (0.5 + 0.04 * k, 2.9 - 0.01 * k), 0.02 * k
            angles, ranges, noise = noisy_scan(world, xy, yaw, std, rng)
            assert noise > 0.5 * std  # read from the scan (the posts read as a little more)
            sensed.add_scan(xy, angles, ranges, world.sensor.range_m, t,
                            noise if allowed else 0.0)
        moved[allowed] = sensed.motion.moved
    # Some 17 000 returns in all: without the allowance hundreds move, with it a few at most.
    assert moved[False] > 100
    assert moved[True] <= 10


def test_a_disc_crossing_is_told_moving_through_noise():
    world = make_world([(4.5, 1.0, 4.5, 5.0)])
    motion, robot, rng = MovingReturns(), np.array([2.0, 3.0]), np.random.default_rng(2)
    share_moving = []
    for k in range(200):
        t = k * SCAN_PERIOD_S
        disc = np.array([3.5, -0.5 + 0.3 * t])
        angles, ranges = ranges_from(world, robot, disc)
        seen = on_disc(robot, angles, ranges, disc) & (ranges < world.sensor.range_m - 0.3)
        ranges = np.where(np.isfinite(ranges), ranges + rng.normal(0.0, 0.03, len(ranges)),
                          ranges)
        used, _, noise = usable_ranges(angles, ranges, (0.0, world.sensor.range_m),
                                       world.sensor.range_m, 0.4)
        moving = motion.classify(robot, angles, used, world.sensor.range_m, t, noise)
        if seen.sum() >= 5 and t > MAX_AGE_S:
            share_moving.append(np.mean(moving[seen]))
    # The disc, 0.3 m/s across the beams 1.5 m ahead, is told moving all the way.
    assert len(share_moving) > 100 and np.median(share_moving) > 0.9
