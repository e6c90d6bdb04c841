"""
Simulator speed: the real-time factor it sustains, and the cost of one scan per ray caster.

Three figures, each beside its baseline:

1. headless core: PhysicsWorld at 100 Hz with a 360 beam lidar at 10 Hz, the robot wandering
   (turning away from near returns) in two_walls; simulated seconds per wall second.
2. the node in lockstep: the Simulator node and a consumer that answers every scan at once
   with a cmd_vel, on one executor and a private context (messages and executor included).
3. one scan, numpy ray-segment intersection (the product's) against pymunk segment queries,
   in both shipped worlds.

Run: ``.venv/bin/python bench/sim_bench.py [--sim-seconds 120]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import timeit

import numpy as np

from ehpf_ros.sim.physics import beam_angles, cast_rays, cast_rays_pymunk, Lidar, PhysicsWorld
from ehpf_ros.world.model import load_world

TARGET_RTF = 50.0  # the target: headless, 360 beams at 10 Hz, physics at 100 Hz
PHYSICS_RATE_HZ = 100.0
SCAN_RATE_HZ = 10.0
CRUISE_MPS = 0.5  # [m/s]
TURN_RADPS = 1.5  # [rad/s]
AVOID_M = 0.6  # [m] turn away when something ahead is this close


def wander(ranges: np.ndarray, angles: np.ndarray) -> tuple[float, float]:
    """Return (v, w): cruise, turning away from the side of the nearest return ahead."""
    ahead = np.abs(angles) < math.radians(40)
    close = ahead & (ranges < AVOID_M)
    if not np.any(close):
        return CRUISE_MPS, 0.2
    side = np.sign(np.mean(angles[close])) or 1.0
    return 0.1, -side * TURN_RADPS


def headless_rtf(sim_seconds: float) -> tuple[float, int]:
    """Return (simulated s per wall s, contacts) of the core stepping and scanning alone."""
    world = load_world('two_walls')
    physics = PhysicsWorld(world, 1.0 / PHYSICS_RATE_HZ)
    lidar = Lidar(world.sensor, physics.wall_geometry())
    steps_per_scan = round(PHYSICS_RATE_HZ / SCAN_RATE_HZ)
    scans = round(sim_seconds * SCAN_RATE_HZ)
    start = time.perf_counter()
    for _ in range(scans):
        ranges = lidar.scan(physics.pose)
        physics.set_command(*wander(ranges, lidar.angles))
        physics.step(steps_per_scan)
    return physics.time_s / (time.perf_counter() - start), physics.contacts


def node_lockstep_rtf(sim_seconds: float) -> float:
    """Return simulated s per wall s of the Simulator node in lockstep with a consumer."""
    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import LaserScan

    from ehpf_ros.nodes import conversions
    from ehpf_ros.nodes.simulator import Simulator

    context = Context()
    rclpy.init(context=context)
    namespace = f'/sim_bench_{os.getpid()}'
    consumer = Node('consumer', context=context, namespace=namespace)
    cmd_pub = consumer.create_publisher(Twist, 'cmd_vel', 10)
    stamps = []

    def answer(scan):
        stamps.append(conversions.seconds_from_stamp(scan.header.stamp))
        ranges = conversions.ranges_from_scan(scan)
        cmd_pub.publish(conversions.twist_message(*wander(ranges, conversions.scan_angles(scan))))

    consumer.create_subscription(LaserScan, 'scan', answer, qos_profile_sensor_data)
    simulator = Simulator(context=context, namespace=namespace, parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('real_time_factor', value=1000.0)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(simulator)
    executor.add_node(consumer)
    try:
        while not stamps:
            executor.spin_once(timeout_sec=0.1)
        start, first = time.perf_counter(), stamps[-1]
        while stamps[-1] - first < sim_seconds:
            executor.spin_once(timeout_sec=1.0)
        return (stamps[-1] - first) / (time.perf_counter() - start)
    finally:
        executor.shutdown()
        simulator.destroy_node()
        consumer.destroy_node()
        rclpy.try_shutdown(context=context)


def scan_costs_us(world_name: str, poses: int = 50) -> tuple[float, float, float]:
    """Return (numpy us, pymunk us, max |difference| m over poses off the walls' bands)."""
    world = load_world(world_name)
    physics = PhysicsWorld(world, 0.01)
    walls = physics.wall_geometry()
    angles = beam_angles(world.sensor)
    rng = np.random.default_rng(0)
    origins = []
    while len(origins) < poses:
        origin = rng.uniform(world.bounds[:2], world.bounds[2:])
        if world.clearance(origin)[0] > world.robot_radius_m:
            origins.append(origin)
    yaws = rng.uniform(-math.pi, math.pi, poses)
    number = 5
    numpy_s = timeit.timeit(lambda: [cast_rays(o, y + angles, walls, world.sensor.range_m)
                                     for o, y in zip(origins, yaws)], number=number)
    pymunk_s = timeit.timeit(lambda: [cast_rays_pymunk(physics.space, o, y + angles,
                                                       world.sensor.range_m)
                                      for o, y in zip(origins, yaws)], number=number)
    difference = 0.0
    for o, y in zip(origins, yaws):
        a = cast_rays(o, y + angles, walls, world.sensor.range_m)
        b = cast_rays_pymunk(physics.space, o, y + angles, world.sensor.range_m)
        both = np.isfinite(a) & np.isfinite(b)
        difference = max(difference, float(np.max(np.abs(a[both] - b[both]), initial=0.0)))
    per_scan = 1e6 / (number * poses)
    return numpy_s * per_scan, pymunk_s * per_scan, difference


def main():
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sim-seconds', type=float, default=120.0)
    args = parser.parse_args()
    print(f'machine: {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}')
    rtf, contacts = headless_rtf(args.sim_seconds)
    print(f'headless core, two_walls, 360 beams @ {SCAN_RATE_HZ:g} Hz, physics '
          f'{PHYSICS_RATE_HZ:g} Hz: {rtf:8.1f} x real time   (target >= {TARGET_RTF:g} x; '
          f'{contacts} contacts in {args.sim_seconds:g} s)')
    node_rtf = node_lockstep_rtf(min(args.sim_seconds, 60.0))
    print(f'Simulator node, lockstep, consumer answering each scan:      {node_rtf:8.1f} x '
          f'real time   (same settings, messages included)')
    for name in ('two_walls', 'house'):
        numpy_us, pymunk_us, difference = scan_costs_us(name)
        beams = load_world(name).sensor.beams
        print(f'one scan, {name:9s} ({beams} beams): numpy {numpy_us:7.1f} us   pymunk '
              f'{pymunk_us:7.1f} us   ({pymunk_us / numpy_us:4.1f} x slower; largest '
              f'difference {difference:.3g} m)')
    print('(a difference above 1e-9 m is pymunk missing a round wall end from an origin in '
          "line with the wall; numpy's is the analytic one, see test_physics.py)")


if __name__ == '__main__':
    main()
