"""The bag recorder: its topic names and QoS, and a bag of a few messages read back."""

import random

import pytest

pytest.importorskip('rosbags')

from geometry_msgs.msg import PoseStamped  # noqa: E402 (after the skip)
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability, QosHistory, QosReliability  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402

from ehpf_ros.nodes import bag_recorder  # noqa: E402
from ehpf_ros.nodes.bag_recorder import (BAG_DEPTH, bag_qos, bag_topic_name,  # noqa: E402
                                         BagRecorder, recording_qos, type_name)
from ehpf_ros.nodes.qos import LATCHED, SENSOR_SOURCE  # noqa: E402

WAIT_S = 10.0  # [s] generous wall bound of each wait
SCANS = 5


def test_bag_topic_names_lose_the_namespace_and_nothing_else():
    """``/ns/scan`` is ``/scan`` in the bag; names outside the namespace stay as they are."""
    assert bag_topic_name('/exp_1/scan', '/exp_1') == '/scan'
    assert bag_topic_name('/exp_1/ehpf/status', '/exp_1') == '/ehpf/status'
    assert bag_topic_name('/exp_1/clock', '/exp_1') == '/clock'
    assert bag_topic_name('/tf', '/exp_1') == '/tf'
    assert bag_topic_name('/exp_10/scan', '/exp_1') == '/exp_10/scan'  # not under /exp_1
    assert bag_topic_name('/a/b/scan', '/a/b') == '/scan'
    assert bag_topic_name('/scan', '/') == '/scan'


def test_qos_in_the_bag_is_what_the_publisher_offers():
    """The rmw values carry over: the scan reliable and volatile, a latched route kept."""
    scan = bag_qos(SENSOR_SOURCE)
    assert (scan.history, scan.depth, scan.reliability, scan.durability) == (
        QosHistory.KEEP_LAST, 5, QosReliability.RELIABLE, QosDurability.VOLATILE)
    route = bag_qos(LATCHED)
    assert (route.depth, route.reliability, route.durability) == (
        1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    assert (route.deadline.sec, route.deadline.nsec) == (0, 0)  # the rmw default
    assert route.avoid_ros_namespace_conventions is False


def test_recording_qos_matches_the_publisher_and_queues_deep():
    """Reliable and transient local where offered, so nothing is lost or missed; deep queue."""
    for offered in (SENSOR_SOURCE, LATCHED):
        qos = recording_qos(offered)
        assert (qos.reliability, qos.durability, qos.depth) == (
            offered.reliability, offered.durability, BAG_DEPTH)
    assert recording_qos(LATCHED).durability is DurabilityPolicy.TRANSIENT_LOCAL
    assert recording_qos(SENSOR_SOURCE).reliability is ReliabilityPolicy.RELIABLE


def test_type_names_are_the_ros2_ones():
    """A message class is named as ``ros2 bag info`` and the type store name it."""
    assert type_name(LaserScan) == 'sensor_msgs/msg/LaserScan'
    assert type_name(PathMsg) == 'nav_msgs/msg/Path'
    assert type_name(Clock) == 'rosgraph_msgs/msg/Clock'


def test_without_rosbags_it_says_what_to_install(monkeypatch, tmp_path):
    """No rosbags: a clear error before any node or file is made."""
    monkeypatch.setattr(bag_recorder, 'Writer', None)
    with pytest.raises(RuntimeError, match='pip install rosbags'):
        BagRecorder(tmp_path / 'bag')
    assert not (tmp_path / 'bag').exists()


@pytest.fixture(name='remapped')
def remapped_fixture():
    """Give a context whose /clock is remapped into a namespace of its own, as the experiment's."""
    import rclpy
    from rclpy.context import Context

    namespace = f'/bag_test_{random.SystemRandom().randrange(16 ** 6):06x}'
    context = Context()
    rclpy.init(args=['test', '--ros-args', '-r', f'/clock:={namespace}/clock'], context=context)
    try:
        yield context, namespace
    finally:
        rclpy.try_shutdown(context=context)


def test_a_bag_of_a_few_messages_reads_back(remapped, tmp_path, spin_until):
    """Names without the namespace, every message, simulated receive time, QoS, definitions."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    context, namespace = remapped
    bag_path = tmp_path / 'bag'
    bag = BagRecorder(bag_path, context=context, namespace=namespace,
                      parameter_overrides=[Parameter('use_sim_time', value=True)])
    source = Node('source', context=context, namespace=namespace)
    executor = SingleThreadedExecutor(context=context)
    expected_topics = {bag_topic_name(bag.resolve_topic_name(name), namespace)
                       for name, _, _ in bag_recorder.BAG_TOPICS}
    try:
        clock_pub = source.create_publisher(Clock, '/clock', 10)
        scan_pub = source.create_publisher(LaserScan, 'scan', SENSOR_SOURCE)
        route_pub = source.create_publisher(PathMsg, 'ehpf/evolved_path', LATCHED)
        route = PathMsg()
        route.header.frame_id = 'map'
        route.poses = [PoseStamped(), PoseStamped()]
        route.poses[1].pose.position.x = 2.5
        route_pub.publish(route)  # before any /clock: stamped 0
        for node in (bag, source):
            executor.add_node(node)
        assert spin_until(executor, lambda: bag.counts['/ehpf/evolved_path'] == 1, WAIT_S)
        assert spin_until(executor, lambda: scan_pub.get_subscription_count() > 0, WAIT_S)
        for k in range(1, SCANS + 1):
            clock = Clock()
            clock.clock.sec = 10 + k
            clock_pub.publish(clock)
            assert spin_until(executor, lambda: bag.counts['/clock'] == k, WAIT_S)
            scan = LaserScan()
            scan.header.stamp.sec = 10 + k
            scan.ranges = [float(k), 2.0 * k]
            scan_pub.publish(scan)
            assert spin_until(executor, lambda: bag.counts['/scan'] == k, WAIT_S)
    finally:
        executor.shutdown()
        bag.destroy_node()
        source.destroy_node()

    assert sorted(p.name for p in bag_path.iterdir()) == ['bag.mcap', 'metadata.yaml']
    # No type store given: the definitions come from the MCAP file, as Foxglove reads them.
    with AnyReader([bag_path]) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == expected_topics
        assert {'/clock', '/scan', '/odom', '/cmd_vel', '/ehpf/status'} <= set(topics)
        assert not any(topic.startswith(namespace) for topic in topics)
        assert topics['/scan'].msgtype == 'sensor_msgs/msg/LaserScan'
        scan_qos = topics['/scan'].ext.offered_qos_profiles[0]
        assert (scan_qos.reliability, scan_qos.durability) == (QosReliability.RELIABLE,
                                                               QosDurability.VOLATILE)
        route_qos = topics['/ehpf/evolved_path'].ext.offered_qos_profiles[0]
        assert route_qos.durability is QosDurability.TRANSIENT_LOCAL
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in
               reader.messages(connections=[topics['/scan'], topics['/ehpf/evolved_path']])]
    routes = [(t, msg) for topic, t, msg in got if topic == '/ehpf/evolved_path']
    scans = [(t, msg) for topic, t, msg in got if topic == '/scan']
    assert [t for t, _ in routes] == [0]
    assert routes[0][1].poses[1].pose.position.x == 2.5
    # Each scan is stamped with the simulated time the recorder had when it came.
    assert [t for t, _ in scans] == [(10 + k) * 10 ** 9 for k in range(1, SCANS + 1)]
    assert [list(msg.ranges) for _, msg in scans] == [[k, 2.0 * k] for k in range(1, SCANS + 1)]
