"""The one way the package's nodes run: init, build, spin, and a clean shutdown."""

from __future__ import annotations

import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException

# What a node's constructor raises for a bad world, mode or parameter (WorldError is a
# ValueError): said once as a fatal log line, and the process exits 1.
STARTUP_ERRORS = (ValueError, InvalidParameterValueException)


def run(node_class, name: str, args=None) -> int:
    """Spin ``node_class()`` until shutdown; return 1 when it cannot start, else 0."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = node_class()
        except STARTUP_ERRORS as error:
            rclpy.logging.get_logger(name).fatal(f'cannot start: {error}')
            return 1
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
