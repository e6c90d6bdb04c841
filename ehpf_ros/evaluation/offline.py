"""
Attempts driven offline, in one process and without ROS: physics, lidar, a planner's ``step``.

The loop the nodes run in lockstep: a scan at the robot's pose, the planner's answer, the
command applied for one scan period of physics, again until the attempt ends. Tests and benches
drive the navigator the planner node runs (or the baseline planner, which keeps its contract)
with it, so that what they measure is the code the nodes run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from ehpf_ros.sim.physics import Lidar, PhysicsWorld
from ehpf_ros.world.model import World
from ehpf_ros.world.scan import usable_ranges

PHYSICS_DT_S = 0.01  # [s] the simulator's default physics step
STEPS_PER_SCAN = 10  # physics steps between scans: 10 Hz, as the simulator


@dataclass
class OfflineAttempt:
    """What one attempt driven offline gave: every step, and the wall time [ms] of each."""

    steps: list = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)
    contacts: int = 0  # contacts with the walls during the attempt

    @property
    def ended(self) -> bool:
        """Whether the planner ended the attempt (GOAL_REACHED or UNREACHABLE)."""
        return bool(self.steps) and self.steps[-1].attempt_ended

    @property
    def planning_ms(self) -> list[float]:
        """Return the wall times [ms] of the steps that solved a local field."""
        return [ms for step, ms in zip(self.steps, self.step_ms) if step.plans]


def world_physics(world: World, dt_s: float = PHYSICS_DT_S) -> tuple[PhysicsWorld, Lidar]:
    """Return the physics world of a world file and the lidar that scans its walls."""
    physics = PhysicsWorld(world, dt_s)
    return physics, Lidar(world.sensor, physics.wall_geometry())


def drive_attempt(planner, physics: PhysicsWorld, lidar: Lidar, max_s: float,
                  on_scan: Callable | None = None,
                  scan_noise_std_m: float = -1.0) -> OfflineAttempt:
    """
    Drive one attempt of ``planner`` for at most ``max_s`` simulated seconds.

    ``planner.step(stamp_s, pose, angles_body, ranges, range_min_m, noise_std_m=)`` answers
    each scan with a step whose ``command`` (v [m/s], w [rad/s]) the robot then drives;
    ``on_scan(pose, ranges, stamp_s)`` sees every scan first, as the lidar gave it (a map built
    beside the planner, say). The planner gets each scan as the planner node passes it on
    (:func:`ehpf_ros.world.scan.usable_ranges`, smoothed for ``scan_noise_std_m`` [m] of
    range noise: negative reads it from each scan, as the node's parameter of that name).
    """
    attempt = OfflineAttempt()
    began, contacts = physics.time_s, physics.contacts
    sensor, radius = physics.world.sensor, physics.world.robot_radius_m
    while physics.time_s - began < max_s:
        pose = physics.pose
        ranges = lidar.scan(pose, physics.changing_geometry())
        if on_scan is not None:
            on_scan(pose, ranges, physics.time_s)
        ranges, _, noise = usable_ranges(lidar.angles, ranges,
                                         (lidar.range_min_m, lidar.range_max_m),
                                         sensor.range_m, 2.0 * radius, scan_noise_std_m)
        started = time.perf_counter()
        step = planner.step(physics.time_s, pose, lidar.angles, ranges, lidar.range_min_m,
                            noise_std_m=noise)
        attempt.step_ms.append((time.perf_counter() - started) * 1e3)
        attempt.steps.append(step)
        if step.attempt_ended:
            break
        physics.set_command(*step.command)
        physics.step(STEPS_PER_SCAN)
    attempt.contacts = physics.contacts - contacts
    return attempt
