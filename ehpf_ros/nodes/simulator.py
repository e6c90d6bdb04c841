"""
The ``simulator`` node: a pymunk world that publishes LaserScan and Odometry and obeys Twist.

Publishes ``scan`` (LaserScan, frame ``scan_frame``), ``odom`` (Odometry ``odom_frame`` ->
``base_frame``), ``ground_truth/odom`` (Odometry ``map_frame`` -> ``base_frame``: the true pose
in the world file's frame), ``/clock``, ``walls`` (MarkerArray in ``map_frame``, latched: the
walls that never change) and ``collisions`` (UInt32, contacts the robot made in this attempt),
in a changing world (:mod:`ehpf_ros.world.changes`) ``changing`` (MarkerArray in ``map_frame``
at every scan: the shut doors, standing attempt walls and moving discs) and ``struck`` (UInt32,
latched: the times a moving disc ran into the robot in this attempt while the robot stood,
turned on the spot or drove away from it),
``estimated/odom`` (Odometry ``map_frame`` ->
``base_frame``: the odometry seen through ``map_frame`` -> ``odom_frame``, the robot's own
estimate of its pose in the world file's frame) and ``~/lockstep`` (Bool, latched: the
``lockstep`` parameter, for the planner to check that it agrees); subscribes ``cmd_vel``
(Twist); serves ``~/reset`` (Trigger). Every stamp is simulated time, which starts at 0.

Frames follow REP 105. ``odom`` is continuous: ``~/reset`` puts the robot back at the world's
start, and the jump shows in the ground truth and in ``map_frame`` -> ``odom_frame`` (identity
until the first reset), never in ``odom``. Where tf2_ros can be imported the node broadcasts
``map_frame`` -> ``odom_frame`` -> ``base_frame`` at every odometry instant and the static
``base_frame`` -> ``scan_frame`` (the lidar sits at the base's centre) on ``/tf_static``.

Simulated time advances in physics steps of ``1 / physics_rate_hz``; at every scan instant the
node publishes /clock, odom, collisions and then the scan, all with the same stamp (a scan late
by ``scan_latency_s`` goes out that much later, still stamped when it was taken, after the
odometry of the instant it arrives, as a lidar's driver delivers it). Without
``lockstep`` simulated time follows the wall clock times ``real_time_factor``. With ``lockstep``
it stops after each scan until a ``cmd_vel`` arrives (at most ``lockstep_timeout_s`` wall
seconds), so that a run is a pure function of the commands and not of the machine's load;
``real_time_factor`` then only caps the speed. Scans are published reliably (REP 2003's
publisher side), so that a consumer that subscribes reliably, as the planner does in lockstep,
gets every scan: the DDS layer sends a lost one again, and lockstep never waits on a scan that
never came.

Faults, each seeded from ``seed`` (a stream of its own, so that one fault's setting never changes
another's draws) and settable while running: range noise, beam dropout and spurious returns in the
lidar; odometry noise (white, per message) and drift (a scale error of the distance counted and a
heading drift per metre), which ``odom``, ``estimated/odom`` and TF carry and the ground truth does
not; a scan lost on the way to every consumer (not published; in lockstep nothing waits for its
answer); a ``cmd_vel`` lost on the way (not obeyed: the robot goes on with the command before,
until ``cmd_timeout_s``; in lockstep it still releases the scan it answers, as the lockstep's own
handshake would); a scan late by ``scan_latency_s`` (in lockstep time stops when it arrives, not
when it was taken). ``~/reset`` relocalises the odometry at the start: the jump of ``map_frame`` ->
``odom_frame`` then also takes away the drift, as a localisation at a known start would.
"""

from __future__ import annotations

import collections
import math
import sys
import time

from geometry_msgs.msg import Twist
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from ehpf_ros.nodes import conversions
from ehpf_ros.nodes.parameters import declare_settings
from ehpf_ros.nodes.instant_publisher import ESTIMATE_TOPIC, InstantPublisher
from ehpf_ros.nodes.pacing import Hold, Pacing
from ehpf_ros.nodes.qos import LATCHED
from ehpf_ros.nodes.runner import run
from ehpf_ros.nodes.simulator_parameters import FAULT_SETTINGS, parse_start_pose, SETTINGS
from ehpf_ros.sim.physics import (beam_increment, DriveLimits, Lidar, MessageLoss, Odometer,
                                  PhysicsWorld, WallGeometry)
from ehpf_ros.world.frames import compose, IDENTITY, inverse
from ehpf_ros.world.model import load_world

MAX_TICK_S = 0.01  # [s] longest wall period of the stepping timer
MIN_TICK_S = 0.001  # [s] shortest wall period of the stepping timer
WARN_EVERY_S = 5.0  # [s] throttle of repeated warnings
ODOMETRY_STREAM, SCAN_LOSS_STREAM, CMD_LOSS_STREAM = 1, 2, 3  # random streams beside the seed

# ESTIMATE_TOPIC too: the benches take the topic of the estimated pose from the simulator.
__all__ = ['ESTIMATE_TOPIC', 'main', 'Simulator']


class Simulator(Node):
    """The simulator node; keyword arguments (context, namespace, overrides) go to Node."""

    def __init__(self, **kwargs):
        super().__init__('simulator', **kwargs)
        value = declare_settings(self, SETTINGS)
        self._read_parameters(value)
        self.world = load_world(self.world_name)

        start_pose = parse_start_pose(value['start_pose'], self.world.bounds)
        self.physics = PhysicsWorld(self.world, 1.0 / self.physics_rate_hz, self._drive_limits(),
                                    self.start_time_s, start_pose)
        self.lidar = Lidar(self.world.sensor, self.physics.wall_geometry(),
                           noise_std_m=self.range_noise_std_m,
                           dropout_probability=self.dropout_probability, seed=self.seed,
                           spurious_probability=self.spurious_probability)
        # Streams of their own: the lidar's draws stay those of seed alone.
        self.odometer = Odometer((self.seed, ODOMETRY_STREAM))
        self.scan_loss = MessageLoss((self.seed, SCAN_LOSS_STREAM))
        self.cmd_loss = MessageLoss((self.seed, CMD_LOSS_STREAM))
        self._apply_faults()
        self.steps_per_scan = max(1, round(self.physics_rate_hz / self.scan_rate_hz))
        self.steps_per_odom = max(1, round(self.physics_rate_hz / self.odom_rate_hz))
        self.scan_period_s = self.steps_per_scan * self.physics.dt
        if not math.isclose(self.scan_period_s * self.scan_rate_hz, 1.0, rel_tol=1e-9):
            self.get_logger().warning(
                f'scan_rate_hz {self.scan_rate_hz} does not divide physics_rate_hz '
                f'{self.physics_rate_hz}: scanning every {self.steps_per_scan} steps '
                f'({1.0 / self.scan_period_s:.4g} Hz)')
        self.rejected_commands = 0  # Twists with NaN or inf fields, ignored
        self.scans_published = 0
        self._on_the_way = collections.deque()  # (physics step it is due at, LaserScan)
        self._last_command_s: float | None = None  # sim time of the last cmd_vel
        self.pacing = Pacing(self.physics.dt, self.scan_period_s, self.lockstep, time.monotonic())
        self.map_from_odom = np.array(IDENTITY)  # jumps at each reset; odom does not

        self.outputs = InstantPublisher(self, self.map_frame, self.odom_frame, self.base_frame,
                                        self.scan_frame)
        # Latched: planner and simulator each take lockstep as a parameter, and a planner
        # started at any time learns the simulator's and says so if the two disagree.
        self.lockstep_pub = self.create_publisher(Bool, '~/lockstep', LATCHED)
        self.cmd_sub = self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, 10)
        self.reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self.outputs.make_tf_broadcasters()
        self.outputs.publish_walls(self.physics.segments, 2.0 * self.physics.half_widths_m)
        self.lockstep_pub.publish(conversions.flag_message(self.lockstep))
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._wall_clock = RosClock(clock_type=ClockType.STEADY_TIME)
        self._timer = self._make_timer()
        mode = 'lockstep' if self.lockstep else f'{self.real_time_factor:g} x real time'
        self.get_logger().info(
            f"world '{self.world.name}' ({self.world.source}), {mode}, physics "
            f'{self.physics_rate_hz:g} Hz, scan {1.0 / self.scan_period_s:g} Hz, '
            f'{self.world.sensor.beams} beams')

    # --- parameters ---------------------------------------------------------------------

    def _read_parameters(self, value: dict):
        self.world_name = value['world']
        self.map_frame = value['map_frame']
        self.odom_frame = value['odom_frame']
        self.base_frame = value['base_frame']
        self.scan_frame = value['scan_frame']
        self.physics_rate_hz = value['physics_rate_hz']
        self.scan_rate_hz = value['scan_rate_hz']
        self.odom_rate_hz = value['odom_rate_hz']
        self.seed = value['seed']
        self.start_time_s = value['start_time_s']
        self.lockstep = value['lockstep']
        self._read_live_parameters(value)

    def _read_live_parameters(self, value: dict):
        self.real_time_factor = value['real_time_factor']
        self.range_noise_std_m = value['range_noise_std_m']
        self.dropout_probability = value['dropout_probability']
        self.spurious_probability = value['spurious_probability']
        self.max_linear_speed_mps = value['max_linear_speed_mps']
        self.max_angular_speed_radps = value['max_angular_speed_radps']
        self.max_linear_accel_mps2 = value['max_linear_accel_mps2']
        self.max_angular_accel_radps2 = value['max_angular_accel_radps2']
        self.holonomic = value['holonomic']
        self.cmd_timeout_s = value['cmd_timeout_s']
        self.lockstep_timeout_s = value['lockstep_timeout_s']
        self.faults = {name: value[name] for name in FAULT_SETTINGS}

    def _drive_limits(self) -> DriveLimits:
        return DriveLimits(max_linear_speed_mps=self.max_linear_speed_mps,
                           max_angular_speed_radps=self.max_angular_speed_radps,
                           max_linear_accel_mps2=self.max_linear_accel_mps2,
                           max_angular_accel_radps2=self.max_angular_accel_radps2,
                           holonomic=self.holonomic)

    def _on_parameters_set(self, parameters):
        # rclpy has already refused values outside the declared ranges (naming the parameter,
        # its limits and the value) and every change to a read-only (start-up) parameter.
        factor = self.real_time_factor
        self._read_live_parameters({name: self.get_parameter(name).value
                                    for name in SETTINGS if SETTINGS[name].live})
        self.physics.limits = self._drive_limits()
        self.lidar.noise_std_m = self.range_noise_std_m
        self.lidar.dropout_probability = self.dropout_probability
        self.lidar.spurious_probability = self.spurious_probability
        self._apply_faults()
        if self.real_time_factor != factor:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self._make_timer()

    def _apply_faults(self):
        faults = self.faults
        self.odometer.noise_std_m = faults['odom_noise_std_m']
        self.odometer.noise_std_rad = faults['odom_noise_std_rad']
        self.odometer.scale_error = faults['odom_scale_error']
        self.odometer.yaw_drift_rad_per_m = faults['odom_yaw_drift_rad_per_m']
        self.scan_loss.probability = faults['scan_loss_probability']
        self.cmd_loss.probability = faults['cmd_vel_loss_probability']
        self.latency_steps = round(faults['scan_latency_s'] / self.physics.dt)

    def _make_timer(self):
        # On the steady clock: this node makes simulated time, so it must not wait for it
        # even if someone starts it with use_sim_time.
        period = min(MAX_TICK_S, max(MIN_TICK_S, self.physics.dt / self.real_time_factor))
        return self.create_timer(period, self._advance, clock=self._wall_clock)

    # --- time ---------------------------------------------------------------------------

    def _advance(self):
        """Step the physics as far as the pacing and the lockstep allow, publishing on the way."""
        now = time.monotonic()
        elapsed = self.pacing.tick(now)
        if not self.pacing.started:
            if self.lockstep and not self._consumer_present():
                return
            self.pacing.started = True
            self._publish_instant(scan=True)
            self._deliver_scans()
            return
        hold = self.pacing.hold(now, self.lockstep_timeout_s)
        if hold is Hold.TIMED_OUT:
            self.get_logger().warning(
                f'lockstep: no cmd_vel answered the scan of sim time '
                f'{self.physics.time_s:.3f} s within {self.lockstep_timeout_s:g} s; going on',
                throttle_duration_sec=WARN_EVERY_S)
        if hold is not Hold.NONE:
            return
        if self.pacing.add_credit(elapsed, self.real_time_factor) and not self.lockstep:
            self.get_logger().warning(
                f'cannot keep up with real_time_factor {self.real_time_factor:g}',
                throttle_duration_sec=WARN_EVERY_S)
        # Steps until the next scan at most, then back to the executor so that consumers of
        # the scan run before the simulation goes on.
        while self.pacing.take_step():
            self._step()
            instant = self.physics.steps % self.steps_per_scan == 0
            if instant or self.physics.steps % self.steps_per_odom == 0:
                self._publish_instant(scan=instant)
            elif self._scan_due():
                # A late scan goes out with the odometry of its delivery: where the robot is
                # by the time the scan comes.
                self._publish_instant(scan=False)
            if self._deliver_scans():
                return

    def _consumer_present(self) -> bool:
        present = (self.outputs.scan_pub.get_subscription_count() > 0
                   and self.cmd_sub.get_publisher_count() > 0)
        if not present:
            self.get_logger().info('lockstep: waiting for a scan subscriber and a cmd_vel '
                                   'publisher', once=True)
        return present

    def _step(self):
        if (self._last_command_s is not None
                and self.physics.time_s - self._last_command_s >= self.cmd_timeout_s):
            self.get_logger().warning(
                f'no cmd_vel for {self.cmd_timeout_s:g} s (sim time): stopping the robot',
                throttle_duration_sec=WARN_EVERY_S)
            self.physics.stop()
            self._last_command_s = None
        before = self.physics.pose
        self.physics.step()
        self.odometer.advance(before, self.physics.pose)

    def _publish_instant(self, scan: bool):
        """Publish /clock, odom, the ground truth (at a scan instant collisions, scan) now."""
        stamp_s = self.physics.time_s
        pose = self.physics.pose
        self.outputs.publish_odometry(stamp_s, pose, self.odometer.reading(pose),
                                      self.physics.velocity, self.map_from_odom)
        if not scan:
            return
        self.outputs.collisions_pub.publish(conversions.count_message(self.physics.contacts))
        changing = self.physics.changing_capsules()
        if changing is not None:
            self.outputs.struck_pub.publish(conversions.count_message(self.physics.struck))
            self.outputs.publish_changing(stamp_s, *changing)
            changing = WallGeometry.of(*changing)
        # Taken even when lost, so that the lidar's draws stay in step.
        ranges = self.lidar.scan(pose, changing)
        if self.scan_loss.drop():
            return
        self._on_the_way.append((self.physics.steps + self.latency_steps,
                                 conversions.laser_scan_message(
                                     ranges, stamp_s, self.scan_frame,
                                     float(self.lidar.angles[0]),
                                     beam_increment(self.world.sensor), self.lidar.range_min_m,
                                     self.lidar.range_max_m, scan_time=self.scan_period_s)))

    def _scan_due(self) -> bool:
        return bool(self._on_the_way) and self._on_the_way[0][0] <= self.physics.steps

    def _deliver_scans(self) -> bool:
        """Publish the scans due by now, stamped when taken; return True if one went out."""
        delivered = False
        while self._scan_due():
            self.outputs.scan_pub.publish(self._on_the_way.popleft()[1])
            self.scans_published += 1
            self.pacing.scan_out(time.monotonic())
            delivered = True
        return delivered

    # --- inputs -------------------------------------------------------------------------

    def _on_cmd_vel(self, msg: Twist):
        answered, discard = self.pacing.answer()
        lost = self.cmd_loss.drop()
        if discard:
            pass  # it answers a scan taken before the reset: the new attempt starts at rest
        elif lost:
            pass  # never arrived: the command before stays until cmd_timeout_s
        elif not conversions.twist_is_finite(msg):
            self.rejected_commands += 1
            self.get_logger().warning(
                f'ignoring a cmd_vel with NaN or infinite fields ({self.rejected_commands} so '
                'far); stopping the robot', throttle_duration_sec=WARN_EVERY_S)
            self.physics.stop()
            self._last_command_s = None
        else:
            vx, vy, w = conversions.velocity_from_twist(msg)
            self.physics.set_command(vx, w, vy)
            self._last_command_s = self.physics.time_s
        if answered:
            self._advance()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        # Odometry goes on from where the robot was: the jump is map -> odom's (REP 105).
        odom_pose = compose(inverse(self.map_from_odom),
                            self.odometer.estimate(self.physics.pose))
        attempt = self.physics.reset()
        self.odometer.relocalise(self.physics.pose)
        self.map_from_odom = compose(self.physics.pose, inverse(odom_pose))
        self._last_command_s = None
        # In lockstep the scan that is out still gets its answer before time goes on (and
        # nothing is published in between), so every later scan shows the reset robot. A scan
        # still on its way shows the robot before the reset: it never arrives.
        self.pacing.reset()
        self._on_the_way.clear()
        response.success = True
        response.message = f'attempt {attempt} started at sim time {self.physics.time_s:.3f} s'
        self.get_logger().info(response.message)
        return response


def main(args=None) -> int:
    """Run the simulator node; return 1 when the world or a parameter is invalid."""
    return run(Simulator, 'simulator', args)


if __name__ == '__main__':
    sys.exit(main())
