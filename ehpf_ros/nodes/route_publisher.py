"""What the optimiser publishes: the evolved route (or none) and the proven path, both latched."""

from __future__ import annotations

from nav_msgs.msg import Path
import numpy as np

from ehpf_ros.learning.evolution import Attempt
from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.memory_keeper import NANOSECONDS_PER_SECOND
from ehpf_ros.nodes.qos import LATCHED
from ehpf_ros.world.model import path_length


class RoutePublisher:
    """The evolved and the proven path, each stamped with the attempt end it answers."""

    def __init__(self, node, frame: str):
        self.frame = frame  # the optimiser's odom_frame
        self.route_pub = node.create_publisher(Path, 'ehpf/evolved_path', LATCHED)
        self.proven_pub = node.create_publisher(Path, 'ehpf/proven_path', LATCHED)
        self.routes_published = 0  # empty ones included

    def publish_route(self, via_points: np.ndarray, stamp_ns: int):
        """Publish a route's via points; none (an empty path) says that no route was evolved."""
        self.route_pub.publish(conversions.path_message(
            via_points, stamp_ns / NANOSECONDS_PER_SECOND, self.frame))
        self.routes_published += 1

    def publish_proven(self, attempts: list[Attempt], stamp_ns: int):
        """Publish the shortest driven path of the attempts that reached the goal, if any."""
        proven = [a.driven_path for a in attempts if a.reached_goal and len(a.driven_path) > 1]
        if proven:
            self.proven_pub.publish(conversions.path_message(
                min(proven, key=path_length), stamp_ns / NANOSECONDS_PER_SECOND, self.frame))
