"""Tests of ehpf_ros.sim.physics: the lidar against analytic distances, the drive, the contacts."""

import math

import numpy as np
import pytest

from ehpf_ros.sim.physics import (beam_angles, beam_increment, cast_rays, cast_rays_pymunk,
                                  DriveLimits, Lidar, limit_velocity, MessageLoss, Odometer,
                                  PhysicsWorld, reported_ranges, WallGeometry, wrap_angle)
from ehpf_ros.world.model import load_world, parse_world, Sensor

HALF = 0.05  # half the wall thickness of the test worlds [m]
DT = 0.01  # [s]
FAST = DriveLimits(max_linear_speed_mps=2.0, max_angular_speed_radps=4.0,
                   max_linear_accel_mps2=1e6, max_angular_accel_radps2=1e6)


def box_world(width=6.0, height=4.0, walls=(), start=(1.0, 1.0, 0.0), sensor_range=10.0,
              fov_deg=360, beams=360, thickness=2 * HALF):
    """Return a world of bounds [0, width] x [0, height]; start is x, y, yaw [rad]."""
    return parse_world({
        'name': 'box', 'bounds': [0.0, 0.0, width, height], 'wall_thickness': thickness,
        'walls': [list(w) for w in walls], 'robot': {'radius': 0.2},
        'start': [start[0], start[1], math.degrees(start[2])], 'goal': [width - 1.0, height - 1.0],
        'sensor': {'range': sensor_range, 'fov_deg': fov_deg, 'beams': beams}})


def distance_to_box_inside(origin, angles, inner):
    """Return the analytic distance from inside the rectangle inner (xmin, ymin, xmax, ymax)."""
    dx, dy = np.cos(angles), np.sin(angles)
    with np.errstate(divide='ignore'):
        tx = np.where(dx > 0, (inner[2] - origin[0]) / dx, (inner[0] - origin[0]) / dx)
        ty = np.where(dy > 0, (inner[3] - origin[1]) / dy, (inner[1] - origin[1]) / dy)
    return np.minimum(np.abs(tx), np.abs(ty))


def lidar_of(world, **kwargs):
    """Return a Lidar on a world's walls."""
    walls = WallGeometry.of(world.segments(), world.wall_thickness_m / 2)
    return Lidar(world.sensor, walls, **kwargs)


@pytest.mark.parametrize('pose', [(1.0, 1.0, 0.0), (3.3, 2.1, 0.7), (5.5, 0.4, -2.9)])
def test_every_beam_reads_the_analytic_distance_inside_a_box(pose):
    """Inside a box every beam hits the inner face of the bounds at the analytic distance."""
    world = box_world()
    ranges = lidar_of(world).scan(np.array(pose))
    expected = distance_to_box_inside(pose, pose[2] + beam_angles(world.sensor),
                                      (HALF, HALF, 6.0 - HALF, 4.0 - HALF))
    assert ranges.shape == (360,)
    assert np.all(np.isfinite(ranges))
    assert np.max(np.abs(ranges - expected)) < 1e-3


def test_beams_beyond_range_read_inf_and_the_rest_the_distance():
    """Near one wall only the beams that reach it within range return; the others are +inf."""
    world = box_world(width=20.0, height=20.0, start=(10.0, 1.0, 0.3), sensor_range=1.5)
    pose = np.array([10.0, 1.0, 0.3])
    ranges = lidar_of(world).scan(pose)
    expected = distance_to_box_inside(pose, pose[2] + beam_angles(world.sensor),
                                      (HALF, HALF, 20.0 - HALF, 20.0 - HALF))
    reachable = expected <= 1.5
    assert 0 < reachable.sum() < 360
    assert np.all(np.isposinf(ranges[~reachable]))
    assert np.max(np.abs(ranges[reachable] - expected[reachable])) < 1e-3


def test_open_space_reads_inf_on_every_beam():
    """In the middle of a large room with a short range nothing returns."""
    world = box_world(width=20.0, height=20.0, start=(10.0, 10.0, 0.0), sensor_range=1.5)
    assert np.all(np.isposinf(lidar_of(world).scan(np.array([10.0, 10.0, 1.0]))))


def test_side_and_round_end_of_an_interior_wall():
    """A beam meets the flat side at x - h, and a beam aimed at an end meets its cap at d - h."""
    world = box_world(walls=[(3.0, 1.0, 3.0, 3.0)], start=(1.0, 2.0, 0.0))
    walls = WallGeometry.of(world.segments(), HALF)
    side = cast_rays(np.array([1.0, 2.0]), np.array([0.0]), walls, 10.0)
    assert side[0] == pytest.approx(2.0 - HALF, abs=1e-9)
    origin = np.array([1.0, 3.5])
    to_end = np.array([math.atan2(3.0 - 3.5, 3.0 - 1.0)])
    cap = cast_rays(origin, to_end, walls, 10.0)
    assert cap[0] == pytest.approx(math.hypot(2.0, 0.5) - HALF, abs=1e-9)


def test_ray_from_inside_a_walls_band_meets_its_round_end():
    """
    From a doorway, in line with the wall, a ray along it meets the round end at the analytic t.

    (pymunk's segment query misses the end from there: one reason the product casts with
    numpy.)
    """
    world = box_world(walls=[(1.0, 2.0, 3.0, 2.0)], start=(3.5, 1.0, 0.0))
    walls = WallGeometry.of(world.segments(), HALF)
    ranges = cast_rays(np.array([3.09, 1.96]), np.array([math.pi]), walls, 10.0)
    assert ranges[0] == pytest.approx(0.09 - math.sqrt(HALF ** 2 - 0.04 ** 2), abs=1e-9)


def test_pymunk_queries_agree_with_the_numpy_caster_away_from_wall_bands():
    """Both ray casters give the same ranges where the origin is not in line with a wall."""
    world = load_world('house')
    physics = PhysicsWorld(world, DT)
    walls = physics.wall_geometry()
    angles = beam_angles(world.sensor)
    rng = np.random.default_rng(4)
    segments = physics.segments
    edges = segments[:, 2:] - segments[:, :2]
    normals = np.column_stack([-edges[:, 1], edges[:, 0]]) / np.hypot(*edges.T)[:, None]
    compared = 0
    while compared < 30:
        origin = rng.uniform((0.3, 0.3), (11.7, 7.7))
        line_distance = np.abs(np.sum((origin - segments[:, :2]) * normals, axis=1))
        if world.clearance(origin)[0] < 0.05 or line_distance.min() < 2 * HALF:
            continue
        yaw = rng.uniform(-math.pi, math.pi)
        numpy_ranges = cast_rays(origin, yaw + angles, walls, 3.0)
        pymunk_ranges = cast_rays_pymunk(physics.space, origin, yaw + angles, 3.0)
        np.testing.assert_array_equal(np.isinf(numpy_ranges), np.isinf(pymunk_ranges))
        hit = np.isfinite(numpy_ranges)
        assert np.max(np.abs(numpy_ranges[hit] - pymunk_ranges[hit]), initial=0.0) < 1e-9
        compared += 1


def post_world(posts, start=(1.0, 2.0, 0.0), walls=()):
    """Return the box world with round posts (x, y, radius)."""
    data = {'name': 'posts', 'bounds': [0.0, 0.0, 6.0, 4.0], 'wall_thickness': 2 * HALF,
            'walls': [list(w) for w in walls], 'circles': [list(p) for p in posts],
            'robot': {'radius': 0.2}, 'start': [start[0], start[1], math.degrees(start[2])],
            'goal': [5.0, 3.0], 'sensor': {'range': 10.0, 'fov_deg': 360, 'beams': 360}}
    return parse_world(data)


def test_every_beam_at_a_post_reads_the_analytic_distance_to_its_circle():
    """Beams that meet a post of radius 0.3 read the nearer root of the ray-circle equation."""
    centre, radius = np.array([3.0, 2.0]), 0.3
    world = post_world([(*centre, radius)])
    origin = np.array([1.0, 2.5])
    angles = beam_angles(world.sensor)
    ranges = cast_rays(origin, angles, PhysicsWorld(world, DT).wall_geometry(), 10.0)
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    along = d @ (centre - origin)
    miss = along ** 2 - (np.sum((centre - origin) ** 2) - radius ** 2)
    hit = (miss > 0) & (along > 0)
    assert 16 <= hit.sum() <= 17  # 2 asin(0.3 / 2.06 m) = 16.7 deg of 1 deg beams
    np.testing.assert_allclose(ranges[hit], along[hit] - np.sqrt(miss[hit]), atol=1e-9)
    assert np.all(ranges[~hit] >= 0.95 - 1e-9)  # the rest meet the box, its nearest side 0.95 m


def test_pymunk_and_numpy_casters_agree_among_posts_and_walls():
    """The pymunk circles of the physics and the numpy caster's round ends are the same posts."""
    world = post_world([(2.0, 1.0, 0.15), (3.5, 2.5, 0.4), (4.5, 1.2, 0.25)],
                       walls=[(1.0, 3.0, 2.5, 3.5)])
    physics = PhysicsWorld(world, DT)
    rng = np.random.default_rng(7)
    angles = beam_angles(world.sensor)
    compared = 0
    while compared < 15:
        origin = rng.uniform((0.3, 0.3), (5.7, 3.7))
        if world.clearance(origin)[0] < 0.05:
            continue
        numpy_ranges = cast_rays(origin, angles, physics.wall_geometry(), 10.0)
        pymunk_ranges = cast_rays_pymunk(physics.space, origin, angles, 10.0)
        hit = np.isfinite(numpy_ranges)
        assert hit.all() and np.max(np.abs(numpy_ranges - pymunk_ranges)) < 1e-9
        compared += 1


def test_driving_into_a_post_stops_at_its_radius_plus_the_robots():
    """Pushed at a post of radius 0.3 the robot stops 0.5 m from its centre; one contact."""
    world = post_world([(3.0, 2.0, 0.3)], start=(1.0, 2.0, 0.0))
    physics = PhysicsWorld(world, DT, DriveLimits(max_linear_speed_mps=1.0))
    physics.set_command(1.0, 0.0)
    clearance = []
    for _ in range(400):
        physics.step()
        clearance.append(world.clearance(physics.pose[:2])[0])
    assert physics.contacts == 1 and physics.touching
    assert min(clearance) > world.robot_radius_m - 0.002
    assert physics.pose[0] == pytest.approx(3.0 - 0.3 - world.robot_radius_m, abs=0.002)


def test_full_circle_beams_spread_over_minus_pi_to_pi():
    """360 beams over a circle: from -pi in steps of 1 degree, pi itself excluded."""
    sensor = Sensor(1.5, 2 * math.pi, 360)
    angles = beam_angles(sensor)
    assert angles[0] == pytest.approx(-math.pi)
    assert angles[-1] == pytest.approx(math.pi - math.radians(1))
    np.testing.assert_allclose(np.diff(angles), beam_increment(sensor))
    assert beam_increment(sensor) == pytest.approx(math.radians(1))


def test_semicircle_covers_exactly_the_forward_half():
    """181 beams over 180 deg run from -pi/2 to pi/2 inclusive, and see only what is ahead."""
    world = box_world(start=(1.0, 2.0, 0.0), fov_deg=180, beams=181)
    angles = beam_angles(world.sensor)
    assert len(angles) == 181
    assert angles[0] == pytest.approx(-math.pi / 2) and angles[-1] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(np.diff(angles), math.radians(1))
    assert beam_increment(world.sensor) == pytest.approx(math.radians(1))
    # Heading +x at 1 m from the west wall: nothing reads the 0.95 m to the wall behind.
    pose = np.array([1.0, 2.0, 0.0])
    ranges = lidar_of(world).scan(pose)
    expected = distance_to_box_inside(pose, angles, (HALF, HALF, 6.0 - HALF, 4.0 - HALF))
    assert np.max(np.abs(ranges - expected)) < 1e-3
    assert ranges[90] == pytest.approx(5.0 - HALF, abs=1e-3)
    assert ranges.min() == pytest.approx(2.0 - HALF, abs=1e-3)  # the side walls, at +-90 deg


def test_noise_and_dropout_are_seeded_and_have_the_asked_statistics():
    """Noise has the asked spread, dropout the asked rate (NaN), and one seed one stream."""
    world = box_world(width=20.0, height=20.0, start=(10.0, 10.0, 0.0), sensor_range=15.0,
                      beams=3600)
    pose = np.array([10.0, 10.0, 0.0])
    clean = lidar_of(world).scan(pose)
    noisy = lidar_of(world, noise_std_m=0.02, dropout_probability=0.1, seed=7)
    first = noisy.scan(pose)
    again = lidar_of(world, noise_std_m=0.02, dropout_probability=0.1, seed=7).scan(pose)
    np.testing.assert_array_equal(first, again)
    dropped = np.isnan(first)
    assert dropped.mean() == pytest.approx(0.1, abs=0.02)
    hit = ~dropped & np.isfinite(clean)
    assert hit.sum() > 2000
    assert np.std(first[hit] - clean[hit]) == pytest.approx(0.02, rel=0.1)
    assert not np.array_equal(noisy.scan(pose), first)  # the stream moves on


def test_spurious_returns_fall_short_of_what_the_beam_sees_on_a_stream_of_their_own():
    """Dust and glints: the asked share of beams, anywhere short; noise and dropout unchanged."""
    world = box_world(width=20.0, height=20.0, start=(10.0, 10.0, 0.0), sensor_range=15.0,
                      beams=3600)
    pose = np.array([10.0, 10.0, 0.0])
    clean = lidar_of(world).scan(pose)
    plain = lidar_of(world, noise_std_m=0.02, dropout_probability=0.1, seed=7).scan(pose)
    dusty = lidar_of(world, noise_std_m=0.02, dropout_probability=0.1, seed=7,
                     spurious_probability=0.05).scan(pose)
    changed = ~np.isnan(plain) & (dusty != plain)
    assert changed.mean() == pytest.approx(0.05 * 0.9, abs=0.015)  # dropout wins where both
    assert np.all(dusty[changed] < clean[changed]) and np.all(dusty[changed] >= 0.0)
    # Spread all along the beam, not near its end.
    assert np.median(dusty[changed] / clean[changed]) == pytest.approx(0.5, abs=0.1)
    assert np.array_equal(np.isnan(dusty), np.isnan(plain))
    np.testing.assert_array_equal(dusty[~changed], plain[~changed])


def test_noise_keeps_inf_and_reports_readings_past_the_limits_by_rep_117():
    """Noise never turns a no-return into a return; past the limits it reads -inf or +inf."""
    world = box_world(width=20.0, height=20.0, start=(10.0, 1.0, 0.0), sensor_range=1.5,
                      beams=3600)
    lidar = lidar_of(world, noise_std_m=0.5, seed=1)
    clean = lidar_of(world).scan(np.array([10.0, 1.0, 0.0]))
    ranges = lidar.scan(np.array([10.0, 1.0, 0.0]))
    assert np.all(np.isposinf(ranges[np.isposinf(clean)]))
    finite = ranges[np.isfinite(ranges)]
    assert finite.min() >= lidar.range_min_m and finite.max() <= 1.5
    # The beams that hit the wall 0.95 m below: noise of 0.5 m takes some below range_min
    # (too close to measure: -inf) and some beyond 1.5 m (no return: +inf), none onto a limit.
    hit = np.isfinite(clean)
    assert np.sum(np.isneginf(ranges[hit])) >= 10 and np.sum(np.isposinf(ranges[hit])) >= 10
    assert not np.any(np.isin(finite, [lidar.range_min_m, 1.5]))


def test_reported_ranges_follow_rep_117():
    """Below range_min -inf, beyond range_max +inf, at the limits and NaN as they are."""
    reported = reported_ranges([-0.3, 0.01, 0.02, 0.7, 1.5, 1.6, np.inf, np.nan], 0.02, 1.5)
    np.testing.assert_array_equal(reported, [-np.inf, -np.inf, 0.02, 0.7, 1.5, np.inf, np.inf,
                                             np.nan])


def test_limit_velocity_clips_speed_then_acceleration():
    """The command is clipped to the speeds, then the change to what the accelerations allow."""
    limits = DriveLimits(max_linear_speed_mps=0.5, max_angular_speed_radps=1.0,
                         max_linear_accel_mps2=1.0, max_angular_accel_radps2=2.0)
    assert limit_velocity((0.0, 0.0, 0.0), (3.0, 0.0, -5.0), limits, 0.1) == pytest.approx(
        (0.1, 0.0, -0.2))
    assert limit_velocity((0.45, 0.0, -0.9), (3.0, 0.0, -5.0), limits, 0.1) == pytest.approx(
        (0.5, 0.0, -1.0))
    assert limit_velocity((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), limits, 0.1)[1] == 0.0
    holonomic = DriveLimits(max_linear_speed_mps=0.5, holonomic=True,
                            max_linear_accel_mps2=100.0)
    assert limit_velocity((0.0, 0.0, 0.0), (3.0, 4.0, 0.0), holonomic, 0.1) == pytest.approx(
        (0.3, 0.4, 0.0))


def test_constant_twist_follows_the_unicycle_arc_within_one_percent():
    """At v = 0.4 m/s, w = 0.3 rad/s for 6 s from (5, 5, 0.5) ends on the analytic arc."""
    world = box_world(width=12.0, height=12.0, start=(5.0, 5.0, 0.5))
    physics = PhysicsWorld(world, DT, FAST)
    physics.set_command(0.4, 0.3)
    physics.step(600)
    v, w, t, yaw0 = 0.4, 0.3, 6.0, 0.5
    expected = np.array([5.0 + v / w * (math.sin(yaw0 + w * t) - math.sin(yaw0)),
                         5.0 - v / w * (math.cos(yaw0 + w * t) - math.cos(yaw0)),
                         wrap_angle(yaw0 + w * t)])
    assert physics.time_s == pytest.approx(6.0)
    travelled = v * t
    assert np.hypot(*(physics.pose[:2] - expected[:2])) < 0.01 * travelled
    assert abs(wrap_angle(physics.pose[2] - expected[2])) < 0.01 * w * t
    assert physics.velocity == pytest.approx((0.4, 0.0, 0.3), abs=1e-9)
    assert physics.contacts == 0


def test_straight_drive_ramps_up_at_the_acceleration_limit():
    """From rest at a = 1 m/s^2 to 0.5 m/s, 4 s cover 0.5 * 4 - 0.5^2 / 2 m within 1 %."""
    world = box_world(width=12.0, height=4.0, start=(1.0, 2.0, 0.0))
    physics = PhysicsWorld(world, DT, DriveLimits(max_linear_speed_mps=0.5,
                                                  max_linear_accel_mps2=1.0))
    physics.set_command(5.0, 0.0)
    physics.step(400)
    assert physics.pose[0] - 1.0 == pytest.approx(2.0 - 0.125, rel=0.01)
    assert physics.pose[1] == pytest.approx(2.0, abs=1e-9)


def test_sideways_command_moves_only_a_holonomic_robot():
    """linear.y moves the robot sideways when holonomic and is ignored otherwise."""
    world = box_world(width=12.0, height=12.0, start=(5.0, 5.0, math.pi / 2))
    # A command moves the robot from the step after it is given: 0.99 s of 1 s here.
    for holonomic, expected_dx in ((True, -0.5 * (1.0 - DT)), (False, 0.0)):
        limits = DriveLimits(max_linear_accel_mps2=1e6, holonomic=holonomic)
        physics = PhysicsWorld(world, DT, limits)
        physics.set_command(0.0, 0.0, vy=0.5)
        physics.step(100)
        assert physics.pose[0] - 5.0 == pytest.approx(expected_dx, abs=1e-9)
        assert physics.pose[1] == pytest.approx(5.0, abs=1e-6)


def test_driving_into_a_wall_counts_one_contact_and_never_enters_it():
    """Pushed into the east wall for 4 s the robot stops at its surface; one contact counts."""
    world = box_world(start=(4.0, 2.0, 0.0))
    physics = PhysicsWorld(world, DT, DriveLimits(max_linear_speed_mps=1.0))
    physics.set_command(1.0, 0.0)
    clearance = []
    for _ in range(400):
        physics.step()
        clearance.append(world.clearance(physics.pose[:2])[0])
    assert physics.contacts == 1 and physics.touching
    assert min(clearance) > world.robot_radius_m - 0.002
    assert physics.pose[0] == pytest.approx(6.0 - HALF - world.robot_radius_m, abs=0.002)
    assert physics.velocity[0] == pytest.approx(0.0, abs=1e-3)


def test_a_glancing_wall_is_slid_along_and_each_new_touch_counts():
    """Heading 30 deg into the north wall the robot slides east; backing off and back is two."""
    world = box_world(width=12.0, start=(2.0, 3.0, math.radians(30)))
    physics = PhysicsWorld(world, DT, FAST)
    physics.set_command(0.5, 0.0)
    physics.step(400)
    assert physics.contacts == 1
    assert physics.pose[1] == pytest.approx(4.0 - HALF - 0.2, abs=0.002)
    # Sliding: the wall takes away the normal part, 0.433 m/s east remains (in body axes).
    along = 0.5 * math.cos(math.radians(30))
    assert physics.velocity[:2] == pytest.approx(
        (along * math.cos(math.radians(30)), -along * math.sin(math.radians(30))), abs=1e-3)
    physics.set_command(-0.5, 0.0)
    physics.step(100)
    assert not physics.touching
    physics.set_command(0.5, 0.0)
    physics.step(200)
    assert physics.contacts == 2


def test_a_corner_touching_two_walls_is_one_contact():
    """Driven into a corner the robot touches two walls at once: that is one contact."""
    world = box_world(start=(4.5, 2.5, math.radians(45)))
    physics = PhysicsWorld(world, DT, FAST)
    physics.set_command(0.5, 0.0)
    physics.step(800)
    assert physics.pose[:2] == pytest.approx((6.0 - 0.25, 4.0 - 0.25), abs=0.003)
    assert physics.contacts == 1


def test_a_fast_robot_at_a_coarse_step_does_not_cross_a_thin_wall():
    """2 m/s at 20 Hz (0.1 m a step) against a 1 cm wall: substeps keep the robot out."""
    world = box_world(walls=[(3.0, 0.0, 3.0, 4.0)], start=(1.0, 2.0, 0.0), thickness=0.01)
    physics = PhysicsWorld(world, 0.05, FAST)
    physics.set_command(2.0, 0.0)
    physics.step(60)
    assert physics.pose[0] == pytest.approx(3.0 - 0.005 - 0.2, abs=0.002)
    assert physics.contacts == 1


def test_reset_starts_a_new_attempt_at_rest_at_the_start():
    """After a collision, reset: start pose, zero velocity and command, no contacts, attempt 2."""
    world = box_world(start=(4.0, 2.0, 0.0))
    physics = PhysicsWorld(world, DT)
    physics.set_command(1.0, 0.5)
    physics.step(500)
    assert physics.contacts >= 1
    assert physics.reset() == 2
    assert physics.pose == pytest.approx((4.0, 2.0, 0.0))
    assert physics.contacts == 0 and physics.attempt == 2
    assert physics.attempt_start_s == pytest.approx(5.0)
    assert not np.any(physics.command)
    physics.step(10)
    assert physics.pose == pytest.approx((4.0, 2.0, 0.0))
    assert physics.velocity == pytest.approx((0.0, 0.0, 0.0))
    assert physics.contacts == 0 and not physics.touching
    assert physics.time_s == pytest.approx(5.1)


def test_same_commands_give_bit_identical_runs():
    """The physics is a pure function of the command sequence."""
    world = load_world('two_walls')
    poses = []
    for _ in range(2):
        physics = PhysicsWorld(world, DT)
        trace = []
        for k in range(300):
            physics.set_command(0.5, math.sin(k / 20.0))
            physics.step()
            trace.append(physics.pose)
        poses.append(np.array(trace))
    np.testing.assert_array_equal(poses[0], poses[1])


def test_invalid_time_step_is_refused():
    """A non-positive dt is an error, not a frozen world."""
    with pytest.raises(ValueError, match='positive'):
        PhysicsWorld(load_world('two_walls'), 0.0)


def test_a_world_started_later_and_elsewhere_goes_on_from_there():
    """start_time_s and start_pose: time and robot go on from them; a reset goes to the start."""
    world = box_world(start=(1.0, 1.0, 0.0))
    physics = PhysicsWorld(world, DT, start_time_s=40.0, start_pose=(3.0, 2.0, 1.0))
    assert physics.time_s == 40.0 and physics.attempt_start_s == 40.0
    assert physics.pose == pytest.approx((3.0, 2.0, 1.0))
    physics.step(10)
    assert physics.time_s == pytest.approx(40.1)
    physics.reset()
    assert physics.pose == pytest.approx((1.0, 1.0, 0.0))
    assert physics.attempt_start_s == pytest.approx(40.1)


def drive_odometer(odometer, steps=1000, speed_mps=0.5, turn_radps=0.0):
    """Count a drive of ``steps`` of DT on a unicycle arc; return the true and estimated pose."""
    pose = np.array([1.0, 1.0, 0.3])
    for _ in range(steps):
        after = pose + DT * np.array([speed_mps * math.cos(pose[2]),
                                      speed_mps * math.sin(pose[2]), turn_radps])
        after[2] = wrap_angle(after[2])
        odometer.advance(pose, after)
        pose = after
    return pose, odometer.estimate(pose)


def test_an_odometer_without_errors_is_the_truth_bit_for_bit():
    """No drift, no noise: the estimate and the reading are the true pose, exactly."""
    odometer = Odometer(seed=3)
    truth, estimate = drive_odometer(odometer, turn_radps=0.4)
    np.testing.assert_array_equal(estimate, truth)
    np.testing.assert_array_equal(odometer.reading(truth), truth)


def test_odometer_scale_error_and_heading_drift_are_those_asked():
    """A straight 5 m: 2 % too far along the heading; 0.01 rad/m turns the heading 0.05 rad."""
    truth, estimate = drive_odometer(Odometer(scale_error=0.02))
    start = np.array([1.0, 1.0])
    assert np.linalg.norm(estimate[:2] - start) == pytest.approx(
        1.02 * np.linalg.norm(truth[:2] - start), rel=1e-9)
    assert estimate[2] == pytest.approx(truth[2], abs=1e-12)
    truth, estimate = drive_odometer(Odometer(yaw_drift_rad_per_m=0.01))
    assert wrap_angle(estimate[2] - truth[2]) == pytest.approx(0.05, rel=1e-6)
    odometer = Odometer(yaw_drift_rad_per_m=0.01)
    drive_odometer(odometer)
    odometer.relocalise((2.0, 3.0, 0.5))
    assert odometer.estimate(np.zeros(3)) == pytest.approx((2.0, 3.0, 0.5))


def test_odometer_noise_is_white_seeded_and_of_the_asked_sigma():
    """Readings scatter round the estimate by sigma, do not accumulate, repeat with the seed."""
    pose = np.array([2.0, 3.0, 0.0])
    first, again = (Odometer(seed=5, noise_std_m=0.03, noise_std_rad=0.01).reading(pose)
                    for _ in range(2))
    odometer = Odometer(seed=5, noise_std_m=0.03, noise_std_rad=0.01)
    many = np.array([odometer.reading(pose) for _ in range(4000)])
    assert np.std(many[:, 0]) == pytest.approx(0.03, rel=0.05)
    assert np.std(many[:, 2]) == pytest.approx(0.01, rel=0.05)
    assert np.mean(many[-1000:, :2], axis=0) == pytest.approx(pose[:2], abs=0.005)
    np.testing.assert_array_equal(first, again)  # the same seed, the same draw
    assert not np.array_equal(first, many[1])


def test_message_loss_drops_the_asked_share_from_a_seeded_stream():
    """A fifth lost over 10 000 messages; the same seed loses the same messages."""
    again = MessageLoss(seed=7, probability=0.2)
    loss = MessageLoss(seed=7, probability=0.2)
    lost = [loss.drop() for _ in range(10000)]
    assert loss.lost == sum(lost)
    assert sum(lost) / len(lost) == pytest.approx(0.2, abs=0.015)
    assert [again.drop() for _ in range(10000)] == lost
    assert not any(MessageLoss(seed=7).drop() for _ in range(1000))


# --- a changing world ----------------------------------------------------------------------

def corridor_with(**changes):
    """Return a 6 m x 3 m corridor (robot at (1, 1.5) facing +x) with the given change keys."""
    return parse_world({
        'name': 'corridor', 'bounds': [0.0, 0.0, 6.0, 3.0], 'wall_thickness': 2 * HALF,
        'walls': [], 'robot': {'radius': 0.2}, 'start': [1.0, 1.5, 0.0], 'goal': [5.0, 1.5],
        'sensor': {'range': 3.0, 'fov_deg': 360, 'beams': 360}, **changes})


def ahead(physics, lidar):
    """Return the range [m] of the beam straight ahead, changes included."""
    ranges = lidar.scan(physics.pose, physics.changing_geometry())
    return float(ranges[np.argmin(np.abs(lidar.angles))])


def test_the_lidar_sees_a_door_only_while_it_is_shut():
    """A door 2 m ahead, open 5 s of every 10: the beam ahead reads it, then nothing in range."""
    world = corridor_with(doors=[{'wall': [3.0, 0.0, 3.0, 3.0], 'period': 10.0, 'open': 5.0}])
    physics = PhysicsWorld(world, DT)
    lidar = Lidar(world.sensor, physics.wall_geometry())
    assert ahead(physics, lidar) == math.inf
    physics.step(600)  # 6 s: shut
    assert ahead(physics, lidar) == pytest.approx(2.0 - HALF)
    physics.reset()  # a new attempt starts its doors' clock again: open
    assert ahead(physics, lidar) == math.inf


def test_an_attempt_wall_stands_from_its_attempt_on():
    """Nothing ahead in attempt 1; from attempt 2 on a wall 2.5 m ahead."""
    world = corridor_with(attempt_walls=[{'wall': [3.5, 0.0, 3.5, 3.0], 'from_attempt': 2}])
    physics = PhysicsWorld(world, DT)
    lidar = Lidar(world.sensor, physics.wall_geometry())
    readings = [ahead(physics, lidar)]
    for _ in range(2):
        physics.reset()
        readings.append(ahead(physics, lidar))
    assert readings == [math.inf, pytest.approx(2.5 - HALF), pytest.approx(2.5 - HALF)]


def test_a_static_world_scans_as_before():
    """Without changes there is nothing extra to cast against, and the scan is the same."""
    world = box_world()
    physics = PhysicsWorld(world, DT)
    assert physics.changing_capsules() is None and physics.changing_geometry() is None
    lidar = Lidar(world.sensor, physics.wall_geometry())
    assert np.array_equal(lidar.scan(physics.pose), lidar.scan(physics.pose, None))


def test_a_disc_that_runs_into_the_standing_robot_is_struck_not_a_contact():
    """The robot stands on the disc's loop: it is pushed, counted in struck, not in contacts."""
    world = corridor_with(moving=[{'radius': 0.2, 'speed': 0.5,
                                   'waypoints': [[1.0, 0.3], [1.0, 2.7], [0.5, 2.7]]}])
    physics = PhysicsWorld(world, DT)
    lidar = Lidar(world.sensor, physics.wall_geometry())
    physics.step(150)  # the disc comes up from below at 0.5 m/s, 5 cm short of the robot
    assert physics.struck == 0 and ahead(physics, lidar) == math.inf
    physics.step(100)
    assert physics.struck == 1 and physics.contacts == 0
    assert physics.pose[1] > 1.5 + 0.1  # it was pushed up


def test_driving_into_a_disc_is_the_robots_contact():
    """A disc bouncing across the corridor ahead, and a robot that drives straight at it."""
    world = corridor_with(moving=[{'radius': 0.3, 'start': [2.5, 1.5], 'velocity': [0.0, 0.0],
                                   'box': [2.0, 1.0, 3.0, 2.0]}])
    physics = PhysicsWorld(world, DT, FAST)
    for _ in range(300):
        physics.set_command(0.5, 0.0)
        physics.step()
    assert physics.contacts == 1 and physics.struck == 0
    assert physics.pose[0] == pytest.approx(2.5 - 0.3 - 0.2, abs=0.01)  # stopped at the disc


def test_a_disc_that_catches_up_with_the_robot_driving_away_is_struck_not_a_contact():
    """A disc at 0.5 m/s comes up from behind a robot driving on at 0.2 m/s: the disc's doing."""
    world = corridor_with(moving=[{'radius': 0.2, 'speed': 0.5,
                                   'waypoints': [[0.3, 1.5], [5.7, 1.5]]}])
    physics = PhysicsWorld(world, DT, FAST)
    for _ in range(200):
        physics.set_command(0.2, 0.0)
        physics.step()
    assert physics.struck == 1 and physics.contacts == 0
    physics.reset()  # the same robot driving back towards the disc is the robot's contact
    physics.body.angle = math.pi
    for _ in range(200):
        physics.set_command(0.2, 0.0)
        physics.step()
    assert physics.contacts == 1 and physics.struck == 0


def test_a_door_does_not_shut_on_the_robot():
    """The robot is in the doorway when its door should shut: it stays open until it left."""
    world = corridor_with(doors=[{'wall': [1.5, 0.0, 1.5, 3.0], 'open_at': [[0.0, 1.0]]}])
    physics = PhysicsWorld(world, DT, FAST)
    for _ in range(110):  # 1.1 s at 0.5 m/s: the robot's centre is 5 cm past the door
        physics.set_command(0.5, 0.0)
        physics.step()
    assert physics.changing_capsules()[0].shape == (0, 4)  # still open
    for _ in range(100):  # by 1.5 s its disk has left the door's capsule
        physics.set_command(0.5, 0.0)
        physics.step()
    segments, half_widths = physics.changing_capsules()
    assert segments.tolist() == [[1.5, 0.0, 1.5, 3.0]] and half_widths.tolist() == [HALF]
    assert physics.contacts == 0 and physics.pose[0] == pytest.approx(2.05, abs=0.02)
