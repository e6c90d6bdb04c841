"""
Where the scan's sensor sits on the robot: TF's static transform where tf2_ros is, else parameters.

A Jazzy install has tf2_ros: the transform from the base frame (the odometry's child frame) to
the scan's frame is looked up once per pair of frames and kept (it is a static mounting). Where
tf2_ros cannot be imported (the venv of the PyPI wheels), or TF has no such transform yet, the
mount comes from the node's ``laser_x_m``, ``laser_y_m`` and ``laser_yaw_rad`` parameters.
"""

from __future__ import annotations

import numpy as np
from rclpy.time import Time

from ehpf_ros.nodes import conversions


class SensorMount:
    """The pose (x, y, yaw) of a sensor frame in the base frame, for one node."""

    def __init__(self, node, parameters: tuple[float, float, float]):
        self.parameters = np.array(parameters, dtype=float)
        self._known: dict[tuple[str, str], np.ndarray] = {}
        self._logger = node.get_logger()
        try:
            from tf2_ros import Buffer, TransformException, TransformListener
        except ImportError:
            self._buffer = None
            self._logger.info('tf2_ros cannot be imported here: the scan frame sits at '
                              f'{self.parameters.tolist()} in the base frame (laser_* '
                              'parameters)')
            return
        self._lookup_error = TransformException
        self._buffer = Buffer()
        self._listener = TransformListener(self._buffer, node)

    def of(self, base_frame: str, sensor_frame: str) -> np.ndarray:
        """Return the sensor frame's pose in the base frame (TF's, else the parameters)."""
        key = (base_frame, sensor_frame)
        if key in self._known:
            return self._known[key]
        if self._buffer is None or not base_frame or not sensor_frame:
            return self.parameters
        try:
            transform = self._buffer.lookup_transform(base_frame, sensor_frame, Time())
        except self._lookup_error:  # no such transform (yet)
            return self.parameters
        mount = conversions.pose_from_transform(transform)
        self._known[key] = mount
        self._logger.info(f"TF: '{sensor_frame}' sits at {np.round(mount, 4).tolist()} in "
                          f"'{base_frame}'")
        return mount
