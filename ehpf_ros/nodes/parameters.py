"""
Node parameters declared from one table: typed default, description with unit, range.

Every node of the package declares its parameters from a ``{name: Setting}`` table, so that a
parameter always has a typed default, a ParameterDescriptor with a description and, where it has
limits, a FloatingPointRange or IntegerRange that rclpy enforces when the parameter is set.
"""

from __future__ import annotations

import dataclasses

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException


@dataclasses.dataclass(frozen=True)
class Setting:
    """A parameter: typed default, unit-bearing description, range; ``live`` if settable."""

    default: object
    description: str
    low: float | None = None
    high: float | None = None
    live: bool = False

    def descriptor(self) -> ParameterDescriptor:
        """Return its ParameterDescriptor (read-only unless live, with its range)."""
        descriptor = ParameterDescriptor(description=self.description, read_only=not self.live)
        if isinstance(self.default, bool) or self.low is None:
            return descriptor
        if isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(self.low),
                                                     to_value=int(self.high), step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor


def declare_settings(node, settings: dict) -> dict:
    """
    Declare every setting on ``node`` and return {name: value} as read once at start-up.

    An override of the wrong type (or an empty one) raises ValueError naming the parameter and
    the type its default has, so that a node's ``main`` refuses to start as for a value out of
    range (rclpy's InvalidParameterValueException), instead of dying of a traceback.
    """
    for name, setting in settings.items():
        try:
            node.declare_parameter(name, setting.default, setting.descriptor())
        except (InvalidParameterTypeException, ParameterUninitializedException) as error:
            raise ValueError(f'parameter {name} must be of type '
                             f'{type(setting.default).__name__} (default '
                             f'{setting.default!r}): {error}') from None
    return {name: node.get_parameter(name).value for name in settings}


# The sensor's pose in the robot's base frame, shared by the nodes that read scans.
MOUNT_SETTINGS = {
    'laser_x_m': Setting(0.0, "x of the scan's frame in the base frame (the odometry's "
                         'child frame), used where TF has no such transform [m]', -5.0, 5.0),
    'laser_y_m': Setting(0.0, "y of the scan's frame in the base frame, used where TF has no "
                         'such transform [m]', -5.0, 5.0),
    'laser_yaw_rad': Setting(0.0, "yaw of the scan's frame in the base frame, used where TF "
                             'has no such transform [rad]', -3.2, 3.2),
}

# How the nodes that read scans take them: the sensor's pose, and its range noise.
SCAN_SETTINGS = {
    **MOUNT_SETTINGS,
    'scan_noise_std_m': Setting(-1.0, "standard deviation of the scans' range noise, for which "
                                'the ranges are smoothed before planner and map use them; '
                                'negative: read from each scan (ehpf_ros.world.scan.'
                                'range_noise_std), 0: the ranges as they are [m]', -1.0, 0.5),
}
