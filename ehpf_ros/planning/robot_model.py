"""What a planner knows before it sees anything: its body, its sensor, the workspace."""

from __future__ import annotations

from dataclasses import dataclass

from ehpf_ros.world.model import Sensor, World


@dataclass(frozen=True)
class RobotModel:
    """What the planner knows before it sees anything: its body, its sensor, the workspace."""

    radius_m: float
    sensor: Sensor
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax [m]
    wall_thickness_m: float  # [m] of the outer walls, which lie on the bounds
    goal: tuple[float, float]  # the default goal [m]

    @classmethod
    def of(cls, world: World) -> RobotModel:
        """
        Return the model of a world's robot: radius, sensor, bounds, goal (not the walls).

        The sensor's range is the one its beams sweep densely enough to plan on
        (:meth:`ehpf_ros.world.model.Sensor.swept_range_m`): the world file's for a lidar of a
        degree or finer out to 11 m, round a robot of 0.1 m or larger.
        """
        return cls(world.robot_radius_m, world.sensor.swept(world.robot_radius_m),
                   tuple(world.bounds), world.wall_thickness_m, tuple(world.goal))
