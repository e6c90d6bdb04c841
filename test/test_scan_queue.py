"""Tests of the optimiser's scans waiting for the odometry of their stamp."""

import numpy as np

from ehpf_ros.nodes.pose_buffer import LookupFailure, PoseBuffer
from ehpf_ros.nodes.scan_queue import ScanQueue


def test_a_scan_within_the_odometry_goes_on_at_once_with_the_interpolated_pose():
    queue = ScanQueue(PoseBuffer(max_extrapolation_s=0.0), depth=3)
    queue.add_pose(0.0, np.array([0.0, 0.0, 0.0]))
    queue.add_pose(1.0, np.array([1.0, 0.0, 0.0]))
    [(scan, lookup)] = queue.add_scan('a', 0.25)
    assert scan == 'a' and lookup.found
    np.testing.assert_allclose(lookup.pose, [0.25, 0.0, 0.0])
    assert queue.waiting == []


def test_scans_ahead_of_the_odometry_wait_and_go_on_in_order_when_it_catches_up():
    queue = ScanQueue(PoseBuffer(max_extrapolation_s=0.0), depth=3)
    assert queue.add_pose(0.0, np.zeros(3)) == []
    assert queue.add_scan('a', 0.5) == [] and queue.add_scan('b', 1.5) == []
    placed = queue.add_pose(1.0, np.array([2.0, 0.0, 0.0]))
    assert [scan for scan, _ in placed] == ['a']
    np.testing.assert_allclose(placed[0][1].pose, [1.0, 0.0, 0.0])
    assert [scan for scan, _ in queue.add_pose(2.0, np.array([4.0, 0.0, 0.0]))] == ['b']
    assert queue.waiting == []


def test_past_the_depth_the_oldest_goes_on_extrapolated_or_with_the_reason_it_has_no_pose():
    queue = ScanQueue(PoseBuffer(max_extrapolation_s=0.2), depth=2)
    queue.add_pose(0.0, np.zeros(3))
    queue.add_pose(1.0, np.array([1.0, 0.0, 0.0]))
    assert queue.add_scan('near', 1.1) == [] and queue.add_scan('far', 5.0) == []
    [(scan, lookup)] = queue.add_scan('farther', 6.0)
    assert scan == 'near' and lookup.found
    np.testing.assert_allclose(lookup.pose, [1.1, 0.0, 0.0])
    [(scan, lookup)] = queue.add_scan('farthest', 7.0)
    assert scan == 'far' and lookup.failure is LookupFailure.TOO_FAR_AHEAD
    assert [scan for scan, _ in queue.waiting] == ['farther', 'farthest']


def test_an_odometry_that_is_not_a_pose_lets_no_scan_go_on():
    queue = ScanQueue(PoseBuffer(), depth=2)
    queue.add_scan('a', 1.0)
    assert queue.add_pose(2.0, np.array([np.nan, 0.0, 0.0])) is None
    assert [scan for scan, _ in queue.waiting] == ['a']
