"""
The planner drives a robot that is not ours: other rates, delays, frames, clock and sensor.

:class:`ForeignRobot` is a minimal robot written here, sharing nothing with the simulator node
but the world file and the ray caster's geometry: its own unicycle integration (acceleration
limited, a command timeout, no physics engine and no reset service), odometry at 50 Hz on its
own timer in ``odom`` -> ``base_footprint``, a laser in frame ``laser`` mounted 3.2 cm behind
the base's centre with its own geometry (beam 0 straight ahead, a 3.5 m range_max), scanning
at 10 Hz, each scan stamped at its acquisition and delivered ``latency_s`` later, some scans
never delivered. No ``/clock`` exists: every stamp comes from the robot's own clock, and the
planner (``use_sim_time`` false) compares message stamps only. The robot's odometry starts at
the world file's start pose (a robot placed at a known pose): the planner takes the world
file's goal and bounds in its odom frame.

The robot's clock is the wall clock from the moment it starts, running ``speedup`` times as
fast; every test runs at 1, so the stamps are wall-clock stamps. (At 2 the planner's compute
time would cost the robot twice its own time: harsher than the conditions asked for, and on a
busy machine its lengths then spread as far as the bound.)
The bounds are the task's own: the goal,
no contact, and a length within 10 % of the lockstep first attempt's with the simulator's sensor
at the base's centre (run here through the experiment core). two_walls
is a tie between the ends of each wall, and which end an attempt rounds turns on where the
scans happen to be taken, a few centimetres apart: the lockstep attempts with a scan every 9,
10 and 11 physics steps (a scan period 10 % either way) drove 16.57, 15.74 and 16.62 m
(2026-12-22), and the foreign robot's timing is no closer to any one of them. The reference is
the longest of those three, and of the same three with the scans as late as the foreign
robot's (the simulator's ``scan_latency_s``): our own robot under the foreign robot's
conditions. 100 ms late, the lockstep robot at 10 steps a scan once turned at the second wall
from one end to the other five times (18.89 m), as the two failing CI runs of this test did
(18.60, 18.72 m); the switch back to a way left before now needs ``replan_back_margin_m``, and
the three drive 16.01, 15.90 and 16.09 m (30 ms late: 15.27, 15.95, 16.44 m; 2026-12-22). What a
delay costs over a family of worlds is ``bench/fault_bench.py``'s.
"""

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from ehpf_ros.evaluation.experiment import ExperimentConfig, run_experiment
from ehpf_ros.nodes import conversions as conv
from ehpf_ros.nodes.planner import Planner
from ehpf_ros.nodes.simulator_parameters import SETTINGS as SIMULATOR_SETTINGS
from ehpf_ros.planning.status import PlannerState
from ehpf_ros.sim.physics import cast_rays, WallGeometry
from ehpf_ros.world.frames import compose
from ehpf_ros.world.model import load_world, path_length

pytestmark = [pytest.mark.ros, pytest.mark.slow]

LENGTH_SLACK = 1.10  # the foreign robot drives at most 10 % more
LOCKSTEP_STEPS_PER_SCAN = (9, 10, 11)  # the reference's scan periods, in physics steps
PHYSICS_RATE_HZ = SIMULATOR_SETTINGS['physics_rate_hz'].default  # [Hz]
MAX_ROBOT_TIME_S = 150.0  # [s] of the robot's own time an attempt may take
STEP_S = 0.005  # [s] the robot's integration step (its own time)
TICK_S = 0.002  # [s] wall period of its timer
ODOM_PERIOD_S = 0.02  # [s] 50 Hz
SCAN_PERIOD_S = 0.1  # [s] 10 Hz
LASER_MOUNT = (-0.032, 0.0, 0.0)  # the laser in base_footprint: x [m], y [m], yaw [rad]
LASER_RANGE_M = 3.5  # [m] its range_max; the planner keeps the world file's 1.5 m
LASER_BEAMS = 360
CMD_TIMEOUT_S = 0.5  # [s] of robot time without cmd_vel: it stops
MAX_LINEAR_MPS = 0.5
MAX_ANGULAR_RADPS = 2.0
LINEAR_ACCEL_MPS2 = 1.5
ANGULAR_ACCEL_RADPS2 = 4.0


def point_to_walls(point, segments: np.ndarray) -> float:
    """Return the distance [m] from a point to the nearest wall centre line (N, 4)."""
    a, b = segments[:, :2], segments[:, 2:]
    ab = b - a
    t = np.clip(np.einsum('ij,ij->i', point - a, ab) / np.einsum('ij,ij->i', ab, ab), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - point, axis=1)))


class ForeignRobot(Node):
    """A unicycle robot with its own clock, odometry and laser (see the module docstring)."""

    def __init__(self, context, namespace, world, speedup=1.0, latency_s=0.03,
                 drop_fraction=0.0, seed=0):
        super().__init__('foreign_robot', context=context, namespace=namespace)
        self.world = world
        self.speedup = speedup
        self.latency_s = latency_s
        self.drop_fraction = drop_fraction
        self.rng = np.random.default_rng(seed)
        self.segments = world.segments(include_bounds=True)
        self.walls = WallGeometry.of(self.segments, world.wall_thickness_m / 2)
        self.beam_angles = 2.0 * math.pi * np.arange(LASER_BEAMS) / LASER_BEAMS  # from ahead
        self.lock = threading.Lock()
        self.pose = np.array(world.start, dtype=float)  # its odometry starts here
        self.velocity = np.zeros(2)  # forward [m/s], turn [rad/s]
        self.command = np.zeros(2)
        self.command_time_s = None
        self.trace = []  # (robot time [s], x, y) at every odometry tick
        self.contacts = 0
        self.in_contact = False
        self.min_clearance_m = math.inf
        self.scans_taken = self.scans_sent = self.commands = 0
        self.outbox = []  # (deliver at [s], LaserScan)
        self.wall_start = time.monotonic()
        self.clock_start = time.time()  # the wall clock's epoch time at the start
        self.now_s = self.clock_start
        self.next_odom_s = self.now_s
        self.next_scan_s = self.now_s
        self.odom_pub = self.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.scan_pub = self.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, 10)
        self.create_timer(TICK_S, self._tick)

    def clock(self) -> float:
        """Return the robot's time [s]: the wall clock at its start, speedup times as fast."""
        return self.clock_start + self.speedup * (time.monotonic() - self.wall_start)

    def _on_cmd_vel(self, msg: Twist):
        vx, _, w = conv.velocity_from_twist(msg)
        with self.lock:
            self.command = np.array([vx, w])
            self.command_time_s = self.clock()
            self.commands += 1

    def _tick(self):
        target = self.clock()
        with self.lock:
            while self.now_s + STEP_S <= target:
                self._integrate(STEP_S)
                if self.now_s >= self.next_odom_s:
                    self._publish_odometry()
                    self.next_odom_s += ODOM_PERIOD_S
                if self.now_s >= self.next_scan_s:
                    self._acquire_scan()
                    self.next_scan_s += SCAN_PERIOD_S
            due = [msg for at, msg in self.outbox if at <= self.now_s]
            self.outbox = [(at, msg) for at, msg in self.outbox if at > self.now_s]
        for msg in due:
            self.scan_pub.publish(msg)
            self.scans_sent += 1

    def _integrate(self, dt: float):
        """Advance the unicycle by dt [s] towards the command, within its limits."""
        if self.command_time_s is not None and self.now_s - self.command_time_s > CMD_TIMEOUT_S:
            self.command = np.zeros(2)
        goal = np.clip(self.command, (-MAX_LINEAR_MPS, -MAX_ANGULAR_RADPS),
                       (MAX_LINEAR_MPS, MAX_ANGULAR_RADPS))
        step = np.array([LINEAR_ACCEL_MPS2, ANGULAR_ACCEL_RADPS2]) * dt
        self.velocity += np.clip(goal - self.velocity, -step, step)
        v, w = self.velocity
        yaw = self.pose[2] + 0.5 * w * dt  # midpoint heading
        self.pose += (v * math.cos(yaw) * dt, v * math.sin(yaw) * dt, w * dt)
        self.pose[2] = math.atan2(math.sin(self.pose[2]), math.cos(self.pose[2]))
        self.now_s += dt
        clearance = (point_to_walls(self.pose[:2], self.segments)
                     - self.world.wall_thickness_m / 2 - self.world.robot_radius_m)
        self.min_clearance_m = min(self.min_clearance_m, clearance)
        touching = clearance < 0.0
        self.contacts += touching and not self.in_contact
        self.in_contact = touching

    def _publish_odometry(self):
        velocity = np.array([self.velocity[0], 0.0, self.velocity[1]])
        self.odom_pub.publish(conv.odometry_message(self.pose, velocity, self.now_s, 'odom',
                                                    'base_footprint'))
        self.trace.append((self.now_s, self.pose[0], self.pose[1]))

    def _acquire_scan(self):
        self.scans_taken += 1
        if self.rng.random() < self.drop_fraction:
            return  # lost on the way: never delivered
        laser = compose(self.pose, LASER_MOUNT)
        ranges = cast_rays(laser[:2], laser[2] + self.beam_angles, self.walls, LASER_RANGE_M)
        msg = conv.laser_scan_message(ranges, self.now_s, 'laser', 0.0,
                                      2.0 * math.pi / LASER_BEAMS, 0.12, LASER_RANGE_M,
                                      scan_time=SCAN_PERIOD_S)
        self.outbox.append((self.now_s + self.latency_s, msg))

    def path_until(self, stamp_s: float) -> np.ndarray:
        """Return the robot's positions (N, 2) from its start up to its time ``stamp_s``."""
        with self.lock:
            return np.array([(x, y) for t, x, y in self.trace if t <= stamp_s + 1e-9])


class StatusWatcher(Node):
    """Hears the planner's statuses."""

    def __init__(self, context, namespace):
        super().__init__('status_watcher', context=context, namespace=namespace)
        self.statuses = []
        self.create_subscription(DiagnosticArray, 'ehpf/status', self._on_status, 50)

    def _on_status(self, msg):
        self.statuses.append(conv.status_from_message(msg))

    def end(self):
        """Return the status that ended the attempt, None while it runs."""
        ends = [s for s in self.statuses if s is not None and s.state.ends_attempt]
        return ends[0] if ends else None


def drive_the_foreign_robot(ros_context, namespace, spin_until, **robot):
    """Run the planner (one attempt) against a ForeignRobot; return (robot, end, planner)."""
    world = load_world('two_walls')
    foreign = ForeignRobot(ros_context, namespace, world, **robot)
    planner = Planner(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('world', value='two_walls'), Parameter('attempts', value=1),
        Parameter('laser_x_m', value=LASER_MOUNT[0]),
        Parameter('laser_y_m', value=LASER_MOUNT[1]),
        Parameter('laser_yaw_rad', value=LASER_MOUNT[2])])
    watcher = StatusWatcher(ros_context, namespace)
    robot_executor = SingleThreadedExecutor(context=ros_context)
    robot_executor.add_node(foreign)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(planner)
    executor.add_node(watcher)
    stop = threading.Event()

    def spin_robot():
        while not stop.is_set():
            robot_executor.spin_once(timeout_sec=0.01)

    thread = threading.Thread(target=spin_robot, daemon=True)
    thread.start()
    try:
        spin_until(executor, lambda: watcher.end() is not None,
                   MAX_ROBOT_TIME_S / foreign.speedup)
        spin_until(executor, lambda: False, 0.3)
    finally:
        stop.set()
        thread.join(timeout=5.0)
        executor.shutdown()
        robot_executor.shutdown()
        for node in (watcher, planner, foreign):
            node.destroy_node()
    return foreign, watcher.end(), planner, watcher


@pytest.fixture(scope='module')
def lockstep_length_m(tmp_path_factory):
    """
    Return longest(latency_s): the longest two_walls attempt 1 [m] through lockstep and the nodes.

    Scanned every 9, 10 and 11 physics steps, each with the scans on time and ``latency_s``
    late (see the module docstring); each latency is run once per module.
    """
    runs = {}

    def lengths_at(latency_s: float) -> list[float]:
        if latency_s not in runs:
            runs[latency_s] = []
            for steps in LOCKSTEP_STEPS_PER_SCAN:
                run = run_experiment(ExperimentConfig(
                    world='two_walls', attempts=1, seed=0, quiet=True,
                    out_dir=tmp_path_factory.mktemp(f'lockstep_{steps}'),
                    simulator_overrides={'scan_rate_hz': PHYSICS_RATE_HZ / steps,
                                         'scan_latency_s': latency_s}))
                record = run.results['attempts'][0]
                assert record['reached_goal'], run.message
                runs[latency_s].append(record['path_length_m'])
            print(f'\nlockstep two_walls attempt 1 at {LOCKSTEP_STEPS_PER_SCAN} physics steps '
                  f'per scan, scans {latency_s * 1e3:g} ms late: '
                  + ', '.join(f'{length:.2f}' for length in runs[latency_s]) + ' m')
        return runs[latency_s]

    def longest(latency_s: float) -> float:
        return max(max(lengths_at(0.0)), max(lengths_at(latency_s)))
    return longest


def check_run(foreign, end, planner, watcher, label, lockstep_m):
    """Print the run's figures and assert the goal, no contact and the length bound."""
    assert end is not None, f'no end within {MAX_ROBOT_TIME_S:g} s: {watcher.statuses[-1:]}'
    path = foreign.path_until(end.stamp_s)
    length = path_length(path)
    refused = [s.message for s in watcher.statuses
               if s is not None and s.state is PlannerState.INVALID_INPUT]
    ratio = length / lockstep_m
    print(f'\n{label}: {end.state.value}, {length:.2f} m ({ratio:.3f} x the longest lockstep '
          f'{lockstep_m:.2f} m), {foreign.contacts} contacts, clearance '
          f'{foreign.min_clearance_m:.3f} m, {end.local_fields} local fields, '
          f'{foreign.scans_sent}/{foreign.scans_taken} scans delivered, {planner.cmd_count} '
          f'cmd_vel, {len(refused)} refused statuses, robot time '
          f'{end.stamp_s - foreign.clock_start:.1f} s, median scan -> cmd_vel '
          f'{np.median(planner.latencies_ms):.1f} ms')
    assert end.state is PlannerState.GOAL_REACHED, end.message
    assert np.linalg.norm(path[-1] - np.array(foreign.world.goal)) <= 0.15
    assert foreign.contacts == 0
    assert length <= LENGTH_SLACK * lockstep_m
    # Every scan delivered was answered (the last one may be on its way).
    assert foreign.scans_sent - planner.cmd_count in (0, 1)


def test_wall_clock_stamps_50_hz_odometry_and_30_ms_late_scans(
        ros_context, ros_namespace, spin_until, lockstep_length_m):
    """Real time, wall-clock stamps, no /clock: the goal, no contact, within 10 % of lockstep."""
    check_run(*drive_the_foreign_robot(ros_context, ros_namespace, spin_until, speedup=1.0,
                                       latency_s=0.03),
              'foreign robot, 30 ms latency, real time', lockstep_length_m(0.03))


def test_a_fifth_of_the_scans_never_arrive(ros_context, ros_namespace, spin_until,
                                           lockstep_length_m):
    """20 % of the scans dropped (seeded): the robot drives on its last command meanwhile."""
    check_run(*drive_the_foreign_robot(ros_context, ros_namespace, spin_until, speedup=1.0,
                                       latency_s=0.03, drop_fraction=0.2, seed=4),
              'foreign robot, 20 % of the scans dropped, real time', lockstep_length_m(0.03))


def test_scans_delivered_100_ms_after_they_were_taken(ros_context, ros_namespace, spin_until,
                                                      lockstep_length_m):
    """Each scan a whole scan period late: planned on from the pose of its own instant."""
    check_run(*drive_the_foreign_robot(ros_context, ros_namespace, spin_until, speedup=1.0,
                                       latency_s=0.1),
              'foreign robot, 100 ms latency, real time', lockstep_length_m(0.1))
