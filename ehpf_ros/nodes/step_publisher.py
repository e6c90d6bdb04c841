"""What the planner publishes of each navigator step, besides its command, and the step's log."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid, Path

from ehpf_ros.nodes import conversions
from ehpf_ros.planning.navigator import Navigator, Step


class StepPublisher:
    """The topics of a step (local fields, segment, attempt so far, statuses), and its log."""

    def __init__(self, node, navigator: Navigator, frame: str):
        self.node = node
        self.navigator = navigator
        self.frame = frame  # the planner's odom_frame, of everything it publishes
        self.local_path_pub = node.create_publisher(Path, 'ehpf/local_path', 10)
        self.path_pub = node.create_publisher(Path, 'ehpf/path', 10)
        self.points_pub = node.create_publisher(PoseArray, 'ehpf/projected_points', 10)
        self.field_pub = node.create_publisher(OccupancyGrid, 'ehpf/local_field', 10)
        self.status_pub = node.create_publisher(DiagnosticArray, 'ehpf/status', 10)

    def publish(self, step: Step, stamp: float):
        """Publish what a navigator step produced, and log its lines."""
        for plan in step.plans:
            if plan.field is not None:
                grid = plan.field.grid
                self.field_pub.publish(conversions.field_grid_message(
                    plan.field.potential, grid.resolution, grid.origin, stamp, self.frame))
        if step.segment is not None:
            self.local_path_pub.publish(conversions.path_message(step.segment, stamp,
                                                                 self.frame))
        self.publish_statuses(step, stamp)
        logger = self.node.get_logger()
        for level, text in step.logs:
            # One call site per severity: rclpy refuses to change it at a site.
            if level == 'debug':
                logger.debug(text)
            elif level == 'info':
                logger.info(text)
            elif level == 'warn':
                logger.warning(text)
            else:
                logger.error(text)

    def publish_statuses(self, step: Step, stamp: float):
        """Publish a step's statuses, after the attempt's path and points (none: nothing)."""
        if not step.statuses:
            return
        # Path and points first: whoever acts on an attempt-ending status finds them in.
        self.path_pub.publish(conversions.path_message(self.navigator.path.points, stamp,
                                                       self.frame))
        self.points_pub.publish(conversions.pose_array_message(
            self.navigator.projected_points, stamp, self.frame))
        for status in step.statuses:
            self.status_pub.publish(conversions.status_message(status))
