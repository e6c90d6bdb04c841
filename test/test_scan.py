"""A scan's range noise read from the scan itself and smoothed away; spurious returns left out."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ehpf_ros.sim.physics import beam_angles, cast_rays, WallGeometry
from ehpf_ros.world.model import parse_world
from ehpf_ros.world.scan import (clean_ranges, denoise_ranges, hit_points, LONE_MAX_GAP_S,
                                 LONE_MAX_JUMP_M, LoneReturns, NOISE_FLOOR_M, range_noise_std,
                                 RESIDUAL_NOISE_M, usable_ranges)

RANGE_M = 3.0  # [m]


POST = (3.0, 3.4, 0.015)  # a thin round post: x, y, radius [m]


def make_world(walls, fov_deg=360, beams=360):
    """Return a 6 m x 6 m world with walls 10 cm thick."""
    return parse_world({
        'name': 'test', 'bounds': [0.0, 0.0, 6.0, 6.0], 'wall_thickness': 0.1,
        'walls': [list(w) for w in walls], 'robot': {'radius': 0.2}, 'start': [1.0, 1.0, 0.0],
        'goal': [5.0, 5.0], 'sensor': {'range': RANGE_M, 'fov_deg': fov_deg, 'beams': beams}})


def true_ranges(world, xy, yaw=0.0):
    """Return the beam angles (body) and exact ranges of a scan from ``xy``, the post too."""
    angles, xy = beam_angles(world.sensor), np.asarray(xy, float)
    walls = WallGeometry.of(world.segments(include_bounds=True), world.wall_thickness_m / 2)
    post = WallGeometry.of(np.array([[POST[0], POST[1], POST[0], POST[1]]]), POST[2])
    ranges = np.minimum(cast_rays(xy, angles + yaw, walls, RANGE_M),
                        cast_rays(xy, angles + yaw, post, RANGE_M))
    return angles, clean_ranges(ranges, 0.0, RANGE_M)


ROOM = make_world([(1.0, 4.0, 4.0, 4.6), (4.5, 0.5, 4.5, 3.0), (2.0, 1.0, 3.2, 2.5)])
POSES = [((0.8, 2.9), 0.0), ((2.2, 3.3), 1.0), ((3.8, 3.2), -2.0), ((1.5, 0.6), 0.5),
         ((5.2, 2.0), 2.5), ((3.6, 5.2), -1.2)]


def noisy(ranges, std, rng):
    """Return the ranges with Gaussian noise on every return."""
    return np.where(np.isfinite(ranges), ranges + rng.normal(0.0, std, len(ranges)), ranges)


@pytest.mark.parametrize('fov_deg, beams', [(360, 360), (270, 271), (180, 181)])
@pytest.mark.parametrize('std', [0.01, 0.03, 0.05])
def test_the_noise_read_from_one_scan_is_the_lidars(std, fov_deg, beams):
    world = make_world([(1.0, 4.0, 4.0, 4.6), (4.5, 0.5, 4.5, 3.0), (2.0, 1.0, 3.2, 2.5)],
                       fov_deg=fov_deg, beams=beams)
    rng = np.random.default_rng(7)
    for xy, yaw in POSES:
        angles, ranges = true_ranges(world, xy, yaw)
        assert range_noise_std(angles, ranges) == 0.0  # corners, edges, a post: no noise
        assert range_noise_std(angles, noisy(ranges, std, rng)) == pytest.approx(std, rel=0.3)


def test_too_few_close_returns_tell_no_noise():
    """A ring of 24 beams, 15 degrees apart, leaves no neighbours close enough to compare."""
    world = make_world([(1.0, 4.0, 4.0, 4.6)], beams=24)
    angles, ranges = true_ranges(world, (2.0, 3.0))
    assert range_noise_std(angles, noisy(ranges, 0.05, np.random.default_rng(1))) == 0.0


def test_smoothing_takes_the_noise_down_and_keeps_edges_and_a_thin_post():
    rng = np.random.default_rng(3)
    std = 0.05
    before, after, exact_all = [], [], []
    for xy, yaw in POSES:
        angles, exact = true_ranges(ROOM, xy, yaw)
        measured = noisy(exact, std, rng)
        smoothed = denoise_ranges(angles, measured, std)
        hit = np.isfinite(exact)
        before.append(measured[hit] - exact[hit])
        after.append(smoothed[hit] - exact[hit])
        exact_all.append(exact[hit])
        assert np.array_equal(np.isfinite(smoothed), hit)  # no return made or lost
    before, after = np.abs(np.concatenate(before)), np.abs(np.concatenate(after))
    near = np.concatenate(exact_all) < 1.0
    # Within 1 m, where the robot keeps its margins, a median of at least 7 beams (1.7 cm apart
    # across the beams) keeps 1.25 / sqrt(7) = 0.47 of the noise: the typical error halves.
    assert np.median(after[near]) < 0.5 * np.median(before[near])
    # Farther out fewer beams lie within reach, and at a corner, an edge or a graze fewer are
    # of the same surface: less comes off, but never more noise than there was.
    assert np.median(after) < 0.7 * np.median(before)
    assert np.sqrt(np.mean(after ** 2)) < np.sqrt(np.mean(before ** 2))
    # The thin post 1 m ahead: its returns stay on it, none takes the range of the wall behind.
    angles, exact = true_ranges(ROOM, (2.0, 3.4))
    points = exact[:, None] * np.column_stack([np.cos(angles), np.sin(angles)]) + (2.0, 3.4)
    post = np.isfinite(exact) & (np.abs(np.hypot(*(points - POST[:2]).T) - POST[2]) < 1e-6)
    assert 1 <= np.count_nonzero(post) <= 3
    smoothed = denoise_ranges(angles, noisy(exact, std, rng), std)
    assert np.all(np.abs(smoothed[post] - exact[post]) < 4 * std)
    assert np.all(exact[~post & (np.abs(angles) < 0.2)] > exact[post].max() + 1.0)


def test_little_noise_leaves_the_ranges_as_they_are():
    angles, exact = true_ranges(ROOM, *POSES[0])
    measured = noisy(exact, 0.005, np.random.default_rng(0))
    small = RESIDUAL_NOISE_M / 1.26  # a median of one beam keeps it all: nothing to smooth
    assert np.array_equal(denoise_ranges(angles, measured, small), measured)
    used, _, noise = usable_ranges(angles, exact, (0.0, RANGE_M), RANGE_M, 0.4)
    assert noise == 0.0 and np.array_equal(used, exact)
    assert NOISE_FLOOR_M < RESIDUAL_NOISE_M


def test_usable_ranges_reads_or_takes_the_noise():
    angles, exact = true_ranges(ROOM, *POSES[1])
    measured = noisy(exact, 0.04, np.random.default_rng(5))
    _, _, read = usable_ranges(angles, measured, (0.0, RANGE_M), RANGE_M, 0.4)
    assert read == pytest.approx(0.04, rel=0.3)
    used, _, given = usable_ranges(angles, measured, (0.0, RANGE_M), RANGE_M, 0.4, 0.0)
    assert given == 0.0 and np.array_equal(used, measured)
    used, _, given = usable_ranges(angles, measured, (0.0, RANGE_M), RANGE_M, 0.4, 0.04)
    assert given == 0.04 and np.array_equal(used, denoise_ranges(angles, measured, 0.04))


def spurious(ranges, share, rng):
    """Return the ranges with a share of the beams given a return short of their own."""
    out = ranges.copy()
    hit = rng.random(len(ranges)) < share
    seen = np.where(np.isfinite(ranges), ranges, RANGE_M)
    out[hit] = rng.uniform(0.05, 1.0, hit.sum()) * seen[hit]
    return out, hit


def test_lone_returns_not_seen_by_the_scan_before_are_left_out():
    """Dust and glints: 2 % of the beams, driving through the room; the thin post stays."""
    lone, rng = LoneReturns(), np.random.default_rng(11)
    made = left_out = kept = lost = 0
    mapped = np.zeros((0, 2))  # what the filter let through so far, as a map would keep it

    def known_distance(points):
        return cKDTree(mapped).query(points)[0] if len(mapped) else np.full(len(points), np.inf)

    for k in range(40):  # 0.04 m a scan, turning a little
        xy, yaw = (0.8 + 0.04 * k, 3.2), 0.03 * k
        angles, exact = true_ranges(ROOM, xy, yaw)
        measured, fake = spurious(exact, 0.02, rng)
        fake &= np.abs(measured - exact) > 0.1  # short of the wall by more than a bit
        used = lone.confirmed(0.1 * k, xy, angles + yaw, measured, 0.0, known_distance)
        mapped = np.vstack([mapped, hit_points(xy, angles + yaw, used)])
        if k == 0:  # nothing to check the first scan against: as it is
            assert np.array_equal(used, measured, equal_nan=True)
            continue
        made += fake.sum()
        left_out += np.isnan(used[fake]).sum()
        real = np.isfinite(exact) & ~fake
        kept += np.isfinite(used[real]).sum()
        lost += np.isnan(used[real]).sum()
        points = exact[:, None] * np.column_stack([np.cos(angles + yaw), np.sin(angles + yaw)])
        post = np.isfinite(exact) & (np.abs(np.hypot(*(points + xy - POST[:2]).T)
                                            - POST[2]) < 1e-6) & ~fake
        assert np.isfinite(used[post]).all()  # seen again, scan after scan
    # Nine in ten; the rest lie near an earlier spurious return that was let through (on the
    # first scan, or near another one close to the sensor, where all beams' returns lie close).
    assert made > 100 and left_out >= 0.9 * made
    assert lost <= 0.001 * kept
    assert lone.left_out == left_out + lost


def test_a_scan_long_after_or_far_from_the_one_before_is_taken_as_it_is():
    lone, rng = LoneReturns(), np.random.default_rng(12)
    angles, exact = true_ranges(ROOM, (1.0, 3.0))
    lone.confirmed(0.0, (1.0, 3.0), angles, exact)
    measured, _ = spurious(exact, 0.05, rng)
    assert np.isnan(lone.confirmed(0.1, (1.0, 3.0), angles, measured)).any()
    later = 0.1 + LONE_MAX_GAP_S + 0.1
    assert np.array_equal(lone.confirmed(later, (1.0, 3.0), angles, measured), measured)
    elsewhere = (1.0 + LONE_MAX_JUMP_M + 0.1, 3.0)
    angles, exact = true_ranges(ROOM, elsewhere)
    measured, _ = spurious(exact, 0.05, rng)
    assert np.array_equal(lone.confirmed(later + 0.1, elsewhere, angles, measured), measured)


def test_a_post_new_to_a_sparse_ring_is_kept_from_its_second_sighting_on():
    """24 beams, 15 degrees apart: a post is one lone return until 0.6 m off."""
    world = make_world([], beams=24)
    lone, post = LoneReturns(), (POST[0], POST[1], 0.075)  # a 15 cm post
    geometry = WallGeometry.of(np.array([[post[0], post[1], post[0], post[1]]]), post[2])
    angles = beam_angles(world.sensor)
    sightings = []
    for k in range(40):  # towards the post along y = 3.4 from 4 m off, 5 cm a scan
        xy = np.array([post[0] - 4.0 + 0.05 * k, post[1]])
        ranges = clean_ranges(cast_rays(xy, angles, geometry, RANGE_M), 0.0, RANGE_M)
        used = lone.confirmed(0.1 * k, xy, angles, ranges)
        if np.isfinite(ranges).any():
            sightings.append(np.isfinite(used).any())
    assert len(sightings) > 10 and not sightings[0] and all(sightings[1:])
