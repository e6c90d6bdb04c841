"""
The experiment's ``bag_recorder`` node: writes what a run's nodes say into an MCAP rosbag2.

Subscribes every topic of :data:`BAG_TOPICS` with ``raw=True``, so that rclpy hands over the CDR
bytes as they came and nothing is deserialised and serialised again, and writes them with the
``rosbags`` library into a rosbag2 folder (``metadata.yaml`` and one ``.mcap`` file) that
``ros2 bag info``, ``ros2 bag play`` and Foxglove open: every connection carries its message
definition and type hash from the Jazzy type store, and the QoS its publisher offers, as
rosbag2 writes them.

Each message is stamped with the time the node receives it on its own clock, as
``ros2 bag record`` does: with ``use_sim_time`` (as the experiment runs it) that is the newest
``/clock`` heard, as with ``ros2 bag record --use-sim-time``, so that the bag plays at the pace
of simulated time and not at the lockstep's uneven wall pace. Topic names in the bag are those
of a user's launch: the node's own namespace (the experiment's private one) is taken off, so
``<ns>/scan`` is recorded as ``/scan`` and ``<ns>/clock`` (remapped) as ``/clock``, and a
``ros2 bag play`` feeds nodes started without a namespace.
"""

from __future__ import annotations

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path as PathMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import MarkerArray

from ehpf_ros.nodes.qos import LATCHED, SENSOR_SOURCE

try:  # optional: only the experiment's --bag needs it (no rosdep key; pip install rosbags)
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
except ImportError:
    Writer = None
try:  # optional, as TF is (the simulator broadcasts only where tf2_ros imports)
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

ROSBAGS_MISSING = 'recording a bag needs the rosbags package: pip install rosbags'
BAG_VERSION = 9  # the rosbag2 metadata version ROS 2 Jazzy writes
BAG_DEPTH = 1000  # messages queued per topic: in lockstep a burst waits rather than is lost
PLAIN = QoSProfile(depth=10)  # what the nodes publish with where no other profile is chosen
TF_STREAM = QoSProfile(depth=100)  # tf2_ros' TransformBroadcaster
TF_STATIC = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)  # its static one

# (name as the nodes use it, message type, the QoS its publisher offers).
BAG_TOPICS = (
    ('/clock', Clock, PLAIN),
    ('scan', LaserScan, SENSOR_SOURCE),
    ('odom', Odometry, PLAIN),
    ('ground_truth/odom', Odometry, PLAIN),
    ('cmd_vel', Twist, PLAIN),
    ('walls', MarkerArray, LATCHED),
    ('ehpf/status', DiagnosticArray, PLAIN),
    ('ehpf/path', PathMsg, PLAIN),
    ('ehpf/local_path', PathMsg, PLAIN),
    ('ehpf/projected_points', PoseArray, PLAIN),
    ('ehpf/local_field', OccupancyGrid, PLAIN),
    ('ehpf/evolved_path', PathMsg, LATCHED),
    ('ehpf/proven_path', PathMsg, LATCHED),
) + ((('/tf', TFMessage, TF_STREAM), ('/tf_static', TFMessage, TF_STATIC))
     if TFMessage is not None else ())


def bag_topic_name(resolved: str, namespace: str) -> str:
    """Return a resolved topic's name in the bag: without the node's namespace, if under it."""
    prefix = namespace.rstrip('/') + '/'
    if prefix != '/' and resolved.startswith(prefix):
        return resolved[len(prefix) - 1:]
    return resolved


def type_name(msg_type) -> str:
    """Return the ROS 2 name of a message class, e.g. ``sensor_msgs/msg/LaserScan``."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


def recording_qos(offered: QoSProfile) -> QoSProfile:
    """Return the QoS to record a topic with: its publisher's reliability and durability, deep."""
    return QoSProfile(depth=BAG_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=offered.reliability, durability=offered.durability)


def _qos_time(duration) -> QosTime:
    seconds, nanoseconds = divmod(duration.nanoseconds, 1_000_000_000)
    return QosTime(seconds, nanoseconds)


def bag_qos(profile: QoSProfile) -> Qos:
    """Return an rclpy QoS profile as the rosbags metadata writes it (same rmw enum values)."""
    return Qos(QosHistory(int(profile.history)), profile.depth,
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               _qos_time(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


class BagRecorder(Node):
    """The bag recorder node; ``path`` is the rosbag2 folder to create (it must not exist)."""

    def __init__(self, path: Path | str, **kwargs):
        if Writer is None:
            raise RuntimeError(ROSBAGS_MISSING)
        super().__init__('bag_recorder', **kwargs)
        self.path = Path(path)
        self.counts: dict[str, int] = {}  # bag topic -> messages written
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        typestore = get_typestore(Stores.ROS2_JAZZY)
        namespace = self.get_namespace()
        for name, msg_type, offered in BAG_TOPICS:
            topic = bag_topic_name(self.resolve_topic_name(name), namespace)
            connection = self._writer.add_connection(
                topic, type_name(msg_type), typestore=typestore,
                offered_qos_profiles=[bag_qos(offered)])
            self.counts[topic] = 0
            self.create_subscription(msg_type, name, self._writing(topic, connection),
                                     recording_qos(offered), raw=True)

    @property
    def messages_written(self) -> int:
        """Return how many messages the bag holds, all topics together."""
        return sum(self.counts.values())

    def _writing(self, topic: str, connection):
        def write(data: bytes):
            if self._writer is not None:
                self._writer.write(connection, self.get_clock().now().nanoseconds, data)
                self.counts[topic] += 1
        return write

    def close(self):
        """Write the MCAP summary and metadata.yaml; later messages are not recorded."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()
