"""Launch-free tests of the simulator node on a private context with a real executor."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool, UInt32
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ehpf_ros.nodes import conversions as conv
from ehpf_ros.nodes.simulator import LATCHED, Simulator
from ehpf_ros.sim.physics import PhysicsWorld
from ehpf_ros.world.frames import compose
from ehpf_ros.world.model import load_world, WorldError

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parent.parent
WAIT_S = 20.0  # [s] generous bound of every wait
RECORD_DEPTH = 1000  # messages a probe subscription queues


class Probe(Node):
    """The other side: records what the simulator publishes, sends cmd_vel, calls reset."""

    def __init__(self, context, namespace, answer=None, scan_qos=qos_profile_sensor_data):
        super().__init__('probe', context=context, namespace=namespace)
        self.answer = answer  # scan index -> Twist, or None to stay silent
        self.arrivals = []  # ('odom' | 'scan', stamp [s]) in arrival order
        self.scans, self.odoms, self.clocks, self.collisions, self.walls = [], [], [], [], []
        self.truths = []  # ground_truth/odom
        self.create_subscription(LaserScan, 'scan', self._on_scan, scan_qos)
        # Deep queues: it records every message, and at 5 x real time odometry comes at 250 Hz,
        # more than a queue of 10 holds while the executor is busy on a loaded machine (a lost
        # odometry left has_scans waiting for ever).
        self.create_subscription(Odometry, 'odom', self._on_odom, RECORD_DEPTH)
        self.create_subscription(Odometry, 'ground_truth/odom', self.truths.append, RECORD_DEPTH)
        self.create_subscription(Clock, '/clock', self.clocks.append, 10)
        self.create_subscription(UInt32, 'collisions', self.collisions.append, LATCHED)
        self.create_subscription(MarkerArray, 'walls', self.walls.append, LATCHED)
        self.lockstep = []  # the simulator's lockstep setting, as it says it
        self.create_subscription(Bool, 'simulator/lockstep', self.lockstep.append, LATCHED)
        self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.reset_client = self.create_client(Trigger, 'simulator/reset')

    def _on_scan(self, msg):
        self.scans.append(msg)
        self.arrivals.append(('scan', conv.seconds_from_stamp(msg.header.stamp)))
        if self.answer is not None:
            self.cmd_pub.publish(self.answer(len(self.scans) - 1))

    def _on_odom(self, msg):
        self.odoms.append(msg)
        self.arrivals.append(('odom', conv.seconds_from_stamp(msg.header.stamp)))

    def scan_times(self):
        """Return the stamps [s] of the scans received."""
        return [conv.seconds_from_stamp(s.header.stamp) for s in self.scans]

    def odom_at(self, stamp_s, truth=False):
        """Return the last odometry (or ground truth) received with this stamp, None if none."""
        same = [o for o in (self.truths if truth else self.odoms)
                if conv.seconds_from_stamp(o.header.stamp) == stamp_s]
        return same[-1] if same else None

    def has_scans(self, count):
        """Tell whether count scans and the odometry and ground truth of each have arrived."""
        return (len(self.scans) >= count
                and all(self.odom_at(t) is not None and self.odom_at(t, truth=True) is not None
                        for t in self.scan_times()))


@pytest.fixture
def rig(ros_context, ros_namespace):
    """Build a simulator (with given overrides) and a probe on one executor; tear both down."""
    nodes = []
    executor = SingleThreadedExecutor(context=ros_context)

    def build(answer=None, scan_qos=qos_profile_sensor_data, **overrides):
        probe = Probe(ros_context, ros_namespace, answer, scan_qos)
        simulator = Simulator(context=ros_context, namespace=ros_namespace,
                              parameter_overrides=[Parameter(k, value=v)
                                                   for k, v in overrides.items()])
        for node in (probe, simulator):
            nodes.append(node)
            executor.add_node(node)
        return simulator, probe, executor

    yield build
    executor.shutdown()
    for node in nodes:
        node.destroy_node()


def forward(speed=0.3, turn=0.0):
    """Return a Twist answer function that always asks for the same velocity."""
    return lambda index: conv.twist_message(speed, turn)


def record_then(publish, topic, record):
    """Wrap a publisher's publish so that it first records (topic, stamp)."""
    def recording(msg):
        record.append((topic, conv.seconds_from_stamp(msg.header.stamp)))
        publish(msg)
    return recording


def call_reset(probe, executor, spin_until):
    """Call ~/reset and return its response."""
    assert probe.reset_client.wait_for_service(timeout_sec=WAIT_S)
    future = probe.reset_client.call_async(Trigger.Request())
    assert spin_until(executor, future.done, WAIT_S)
    return future.result()


def test_scan_odom_clock_walls_and_cmd_vel_are_exchanged(rig, spin_until):
    """A free-running simulator obeys cmd_vel and publishes scan, odom, clock, walls, count."""
    simulator, probe, executor = rig(answer=forward(0.3), real_time_factor=2.0,
                                     odom_rate_hz=50.0)
    world = simulator.world
    published = []  # (topic, stamp [s]) in the order the simulator publishes
    outputs = simulator.outputs
    for publisher, topic in ((outputs.odom_pub, 'odom'), (outputs.scan_pub, 'scan')):
        publisher.publish = record_then(publisher.publish, topic, published)
    assert spin_until(executor, lambda: probe.has_scans(12), WAIT_S)

    scan = probe.scans[-1]
    assert scan.header.frame_id == 'base_scan' and len(scan.ranges) == 360
    assert scan.angle_min == pytest.approx(-math.pi)
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360)
    assert scan.range_max == pytest.approx(1.5) and 0.0 < scan.range_min < 0.2
    ranges = conv.ranges_from_scan(scan)
    assert np.all(np.isposinf(ranges) | (ranges <= 1.5)) and not np.any(np.isnan(ranges))
    times = probe.scan_times()
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-9)
    # Every scan has odometry of the same instant, published just before it (which of the
    # two a subscriber's executor hands over first is not up to the publisher), and odometry
    # runs at 50 Hz in between.
    scans_out = [i for i, (topic, _) in enumerate(published) if topic == 'scan']
    assert len(scans_out) >= 12
    for i in scans_out:
        assert published[i - 1] == ('odom', published[i][1])
    odom_times = [t for topic, t in published if topic == 'odom']
    np.testing.assert_allclose(np.diff(odom_times), 0.02, atol=1e-9)
    clock = [conv.seconds_from_stamp(c.clock) for c in probe.clocks]
    assert clock == sorted(clock) and clock[-1] >= times[-1] - 0.1
    odom = probe.odoms[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    # Before any reset odom coincides with the world file's frame: the ground truth is equal.
    truth = probe.odom_at(conv.seconds_from_stamp(odom.header.stamp), truth=True)
    assert (truth.header.frame_id, truth.child_frame_id) == ('map', 'base_link')
    np.testing.assert_array_equal(conv.pose_from_odometry(truth), conv.pose_from_odometry(odom))
    assert probe.walls[-1].markers[0].header.frame_id == 'map'
    pose = conv.pose_from_odometry(odom)
    heading = np.array([math.cos(world.start[2]), math.sin(world.start[2])])
    moved = float(np.dot(pose[:2] - world.start[:2], heading))
    assert moved > 0.2 and moved == pytest.approx(np.hypot(*(pose[:2] - world.start[:2])))
    assert conv.velocity_from_odometry(odom)[0] == pytest.approx(0.3, abs=1e-6)
    assert probe.walls and np.array_equal(conv.segments_from_markers(probe.walls[-1]),
                                          world.segments())
    assert probe.collisions[-1].data == 0


def test_reset_brings_the_robot_back_to_the_start(rig, spin_until):
    """
    After ~/reset the robot is at the start, at rest, in attempt 2 with no collisions.

    The ground truth (map frame) shows the jump back; odom goes on from where it was (REP 105:
    odom is continuous, map -> odom takes the jump).
    """
    simulator, probe, executor = rig(answer=forward(0.5), real_time_factor=5.0)
    assert spin_until(executor, lambda: probe.has_scans(10), WAIT_S)
    probe.answer = None
    response = call_reset(probe, executor, spin_until)
    assert response.success
    assert response.message.startswith('attempt 2 started at sim time ')
    reset_at = float(response.message.split()[-2])
    assert spin_until(executor, lambda: (probe.scan_times()[-1] > reset_at + 0.25
                                         and probe.has_scans(len(probe.scans))), WAIT_S)
    last = probe.scan_times()[-1]
    truth = probe.odom_at(last, truth=True)
    np.testing.assert_allclose(conv.pose_from_odometry(truth), simulator.world.start, atol=1e-6)
    np.testing.assert_allclose(conv.velocity_from_odometry(truth), 0.0, atol=1e-9)
    assert simulator.physics.attempt == 2 and probe.collisions[-1].data == 0
    # odom: no step between two messages longer than the robot drives in one (0.5 m/s, 0.1 s).
    stamps = [conv.seconds_from_stamp(o.header.stamp) for o in probe.odoms]
    poses = np.array([conv.pose_from_odometry(o)[:2] for o in probe.odoms])
    assert stamps == sorted(stamps) and stamps[0] < reset_at < stamps[-1]
    assert np.linalg.norm(np.diff(poses, axis=0), axis=1).max() <= 0.5 * 0.1 + 1e-6
    truths = np.array([conv.pose_from_odometry(o)[:2] for o in probe.truths])
    jumps = np.linalg.norm(np.diff(truths, axis=0), axis=1)
    assert jumps.max() > 2.0 * 0.5 * 0.1  # the jump back, farther than a step could drive
    after = conv.pose_from_odometry(probe.odom_at(last))
    np.testing.assert_allclose(compose(simulator.map_from_odom, after), simulator.world.start,
                               atol=1e-6)


def test_lockstep_holds_time_until_the_scan_is_answered(rig, spin_until):
    """Unanswered, time stays at the first scan; answered, it runs scan by scan."""
    simulator, probe, executor = rig(lockstep=True, real_time_factor=1000.0,
                                     lockstep_timeout_s=60.0)
    assert spin_until(executor, lambda: len(probe.scans) >= 1, WAIT_S)
    spin_until(executor, lambda: False, 1.0)
    assert probe.scan_times() == [0.0]
    assert max(conv.seconds_from_stamp(c.clock) for c in probe.clocks) == 0.0
    assert simulator.physics.time_s == 0.0

    probe.answer = forward(0.3)
    probe.cmd_pub.publish(probe.answer(0))
    assert spin_until(executor, lambda: len(probe.scans) >= 21, WAIT_S)
    probe.answer = None
    spin_until(executor, lambda: False, 0.5)
    # Every scan arrived, one every 0.1 s of sim time, and time holds at the unanswered one.
    times = probe.scan_times()
    np.testing.assert_allclose(times, 0.1 * np.arange(len(times)), atol=1e-9)
    assert simulator.scans_published == len(times)
    assert simulator.physics.time_s == pytest.approx(times[-1], abs=1e-12)


def test_lockstep_scans_reach_a_reliable_subscriber(rig, spin_until):
    """Scans are offered reliably: a consumer that must lose none subscribes so and is served."""
    simulator, probe, executor = rig(answer=forward(0.3), lockstep=True, real_time_factor=1000.0,
                                     scan_qos=QoSProfile(
                                         depth=5, reliability=ReliabilityPolicy.RELIABLE))
    offered = simulator.get_publishers_info_by_topic(simulator.outputs.scan_pub.topic_name)
    assert [info.qos_profile.reliability for info in offered] == [ReliabilityPolicy.RELIABLE]
    assert spin_until(executor, lambda: probe.has_scans(10), WAIT_S)
    np.testing.assert_allclose(probe.scan_times()[:10], 0.1 * np.arange(10), atol=1e-9)


@pytest.mark.parametrize('lockstep', [True, False])
def test_the_lockstep_setting_is_published_latched(rig, spin_until, lockstep):
    """~/lockstep says the setting once, latched, for a planner to compare with its own."""
    _, probe, executor = rig(lockstep=lockstep, real_time_factor=5.0)
    assert spin_until(executor, lambda: probe.lockstep, WAIT_S)
    spin_until(executor, lambda: False, 0.3)
    assert [conv.flag_from_message(m) for m in probe.lockstep] == [lockstep]


def test_lockstep_run_is_the_pure_physics_of_its_commands(rig, spin_until):
    """The poses at the scans equal a direct replay of the same commands in PhysicsWorld."""
    def turning(index):
        return conv.twist_message(0.4, 0.8 * math.sin(index / 3.0))

    simulator, probe, executor = rig(answer=turning, lockstep=True, real_time_factor=1000.0)
    assert spin_until(executor, lambda: probe.has_scans(25), WAIT_S)
    replay = PhysicsWorld(load_world('two_walls'), 0.01, simulator.physics.limits)
    for index in range(24):
        command = conv.velocity_from_twist(turning(index))
        replay.set_command(command[0], command[2])
        replay.step(10)
        odom = probe.odom_at(round(replay.time_s, 9))
        np.testing.assert_allclose(conv.pose_from_odometry(odom), replay.pose, atol=1e-9)


def test_lockstep_reset_while_a_scan_is_out_shows_the_reset_pose(rig, spin_until):
    """A reset during the wait: the answer still releases time, later scans are at the start."""
    simulator, probe, executor = rig(answer=forward(0.5), lockstep=True,
                                     real_time_factor=1000.0, lockstep_timeout_s=60.0)
    assert spin_until(executor, lambda: probe.has_scans(10), WAIT_S)
    probe.answer = None
    spin_until(executor, lambda: False, 0.3)
    out = len(probe.scans)
    response = call_reset(probe, executor, spin_until)
    assert response.success and len(probe.scans) == out  # still waiting, nothing published
    probe.answer = forward(0.5)
    probe.cmd_pub.publish(forward(0.5)(0))
    assert spin_until(executor, lambda: probe.has_scans(out + 1), WAIT_S)
    first_after = probe.scans[out]
    truth = probe.odom_at(conv.seconds_from_stamp(first_after.header.stamp), truth=True)
    np.testing.assert_allclose(conv.pose_from_odometry(truth), simulator.world.start, atol=1e-9)


def test_lockstep_gives_up_waiting_after_its_timeout(rig, spin_until):
    """Nobody answers: after lockstep_timeout_s of wall time the simulation goes on."""
    simulator, probe, executor = rig(lockstep=True, real_time_factor=1000.0,
                                     lockstep_timeout_s=0.2)
    assert spin_until(executor, lambda: len(probe.scans) >= 3, WAIT_S)
    assert probe.scan_times()[:3] == pytest.approx([0.0, 0.1, 0.2])


def test_a_twist_with_nan_is_ignored_and_stops_the_robot(rig, spin_until):
    """A cmd_vel with NaN is counted, not obeyed, and the robot decelerates to rest."""
    def answer(index):
        return conv.twist_message(math.nan if index >= 8 else 0.4, 0.0)

    simulator, probe, executor = rig(answer=answer, lockstep=True, real_time_factor=1000.0)
    assert spin_until(executor, lambda: probe.has_scans(16), WAIT_S)
    assert simulator.rejected_commands >= 7
    assert conv.velocity_from_odometry(probe.odom_at(0.8))[0] == pytest.approx(0.4)
    last = probe.odom_at(probe.scan_times()[-1])
    assert conv.velocity_from_odometry(last) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert np.all(np.isfinite(conv.pose_from_odometry(last)))
    assert not np.any(simulator.physics.command)


def test_silence_on_cmd_vel_beyond_the_timeout_stops_the_robot(rig, spin_until):
    """One cmd_vel, then none: after cmd_timeout_s of sim time the robot comes to rest."""
    simulator, probe, executor = rig(answer=None, real_time_factor=5.0, cmd_timeout_s=0.3)
    assert spin_until(executor, lambda: probe.cmd_pub.get_subscription_count() > 0, WAIT_S)
    probe.cmd_pub.publish(conv.twist_message(0.4, 0.0))
    assert spin_until(executor, lambda: simulator.physics.velocity[0] > 0.39, WAIT_S)
    started = simulator.physics.time_s
    assert spin_until(executor, lambda: simulator.physics.time_s > started + 1.0, WAIT_S)
    poses = [conv.pose_from_odometry(o) for o in probe.odoms[-5:]]
    np.testing.assert_allclose(poses, [poses[-1]] * 5, atol=1e-12)  # at rest
    moved = np.hypot(*(poses[-1][:2] - np.array(simulator.world.start[:2])))
    # 0.2 s up to 0.4 m/s, 0.1 s at it, 0.2 s down: 0.12 m, obeyed for the timeout, no longer.
    assert moved == pytest.approx(0.12, abs=0.005)


def test_an_out_of_range_parameter_is_refused_with_the_reason(rig):
    """Out of range or read-only: refused, with name and limits; in range and live: applied."""
    simulator, _, _ = rig()
    result = simulator.set_parameters([Parameter('real_time_factor', value=5000.0)])[0]
    assert not result.successful
    assert 'real_time_factor' in result.reason and 'Max: 1000.0' in result.reason
    assert simulator.real_time_factor == 1.0
    result = simulator.set_parameters([Parameter('world', value='house')])[0]
    assert not result.successful and 'read-only' in result.reason
    assert simulator.world.name == 'two_walls'
    assert simulator.set_parameters([Parameter('max_linear_speed_mps', value=1.2)])[0].successful
    assert simulator.physics.limits.max_linear_speed_mps == 1.2
    assert simulator.set_parameters([Parameter('dropout_probability', value=0.5)])[0].successful
    assert simulator.lidar.dropout_probability == 0.5


def test_an_out_of_range_override_fails_the_construction(ros_context, ros_namespace):
    """A start-up value outside its range does not build a simulator."""
    with pytest.raises(InvalidParameterValueException, match='physics_rate_hz'):
        Simulator(context=ros_context, namespace=ros_namespace,
                  parameter_overrides=[Parameter('physics_rate_hz', value=5.0)])


def test_an_invalid_world_file_fails_the_construction(ros_context, ros_namespace, tmp_path):
    """A world file without its walls is refused with the file and the problem named."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nbounds: [0, 0, 1, 1]\n')
    with pytest.raises(WorldError, match='missing key'):
        Simulator(context=ros_context, namespace=ros_namespace,
                  parameter_overrides=[Parameter('world', value=str(bad))])


def test_an_unknown_world_ends_main_with_exit_code_1():
    """`python -m ehpf_ros.nodes.simulator -p world:=nope` says why and exits with 1."""
    done = subprocess.run(
        [sys.executable, '-m', 'ehpf_ros.nodes.simulator', '--ros-args', '-p', 'world:=nope'],
        cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert "world 'nope'" in done.stderr and 'two_walls' in done.stderr


def test_started_with_use_sim_time_it_still_makes_time(rig, spin_until):
    """The stepping timer runs on the steady clock, so use_sim_time cannot stall the clock."""
    _, probe, executor = rig(use_sim_time=True, real_time_factor=5.0)
    assert spin_until(executor, lambda: probe.has_scans(5), WAIT_S)
    np.testing.assert_allclose(probe.scan_times()[:5], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-9)


def test_lost_scans_are_never_published_and_lockstep_goes_on_without_them(rig, spin_until):
    """A third lost in lockstep: fewer scans than scan instants, no wait on the lost ones."""
    simulator, probe, executor = rig(answer=forward(), lockstep=True, real_time_factor=50.0,
                                     lockstep_timeout_s=3600.0, scan_loss_probability=0.3,
                                     seed=4)
    assert spin_until(executor, lambda: len(probe.scans) >= 40, WAIT_S)
    taken = simulator.scans_published + simulator.scan_loss.lost
    assert simulator.scan_loss.lost > 0 and simulator.scans_published >= 40
    assert simulator.scan_loss.lost == pytest.approx(0.3 * taken, abs=4 * math.sqrt(taken))
    # Every scan instant got its odometry, the lost scans' too; the scans' stamps skip them.
    scan_period = 1.0 / 10.0
    gaps = np.diff(probe.scan_times())
    assert np.all(gaps >= scan_period - 1e-9) and np.any(gaps > 1.5 * scan_period)


def test_a_late_scan_keeps_its_stamp_and_follows_the_odometry_of_its_arrival(rig, spin_until):
    """scan_latency_s 0.04: stamped when taken, out 40 ms later; in lockstep time holds there."""
    simulator, probe, executor = rig(answer=forward(0.4), lockstep=True, real_time_factor=1000.0,
                                     lockstep_timeout_s=60.0, scan_latency_s=0.04)
    published = []
    outputs = simulator.outputs
    for publisher, topic in ((outputs.odom_pub, 'odom'), (outputs.scan_pub, 'scan')):
        publisher.publish = record_then(publisher.publish, topic, published)
    assert spin_until(executor, lambda: probe.has_scans(20), WAIT_S)
    probe.answer = None
    spin_until(executor, lambda: False, 0.5)
    times = probe.scan_times()
    np.testing.assert_allclose(times, 0.1 * np.arange(len(times)), atol=1e-9)
    assert simulator.physics.time_s == pytest.approx(times[-1] + 0.04, abs=1e-9)
    scans = [index for index, (topic, _) in enumerate(published) if topic == 'scan']
    assert len(scans) >= 19
    for index in scans:  # the odometry just before a scan is that of its arrival
        assert published[index - 1][0] == 'odom'
        assert published[index - 1][1] == pytest.approx(published[index][1] + 0.04, abs=1e-9)
    # What a scan shows is the world from where it was taken: the same ranges as a scan
    # taken on time at that pose.
    pose = conv.pose_from_odometry(probe.odom_at(times[-1], truth=True))
    np.testing.assert_allclose(conv.ranges_from_scan(probe.scans[-1]),
                               simulator.lidar.scan(pose), atol=1e-6)


def test_lost_cmd_vel_are_not_obeyed(rig, spin_until):
    """Every cmd_vel lost: the robot never moves, though lockstep takes them as answers."""
    simulator, probe, executor = rig(answer=forward(0.5), lockstep=True, real_time_factor=50.0,
                                     cmd_vel_loss_probability=1.0)
    assert spin_until(executor, lambda: probe.has_scans(20), WAIT_S)
    assert simulator.cmd_loss.lost >= 19
    truth = conv.pose_from_odometry(probe.truths[-1])
    assert truth == pytest.approx(load_world('two_walls').start[:3], abs=1e-9)


def test_estimated_odometry_is_the_truth_without_faults_and_drifts_with_them(
        ros_context, ros_namespace, spin_until):
    """estimated/odom: the ground truth bit for bit when clean; off by the drift when not."""
    executor = SingleThreadedExecutor(context=ros_context)
    nodes = []
    try:
        ends = {}
        for drift in (0.0, 0.05):
            namespace = f'{ros_namespace}_{len(nodes)}'
            probe = Probe(ros_context, namespace, forward(0.5))
            estimates = []
            probe.create_subscription(Odometry, 'estimated/odom', estimates.append, 1000)
            simulator = Simulator(context=ros_context, namespace=namespace, parameter_overrides=[
                Parameter('lockstep', value=True), Parameter('real_time_factor', value=50.0),
                Parameter('odom_scale_error', value=drift)])
            nodes += [probe, simulator]
            executor.add_node(probe)
            executor.add_node(simulator)
            assert spin_until(executor, lambda: probe.has_scans(30) and len(estimates) >= 30,
                              WAIT_S)
            stamp = conv.seconds_from_stamp(estimates[29].header.stamp)
            truth = probe.odom_at(stamp, truth=True)
            ends[drift] = (conv.pose_from_odometry(estimates[29]), conv.pose_from_odometry(truth))
            executor.remove_node(probe)
            executor.remove_node(simulator)
        estimate, truth = ends[0.0]
        np.testing.assert_array_equal(estimate, truth)
        estimate, truth = ends[0.05]
        start = np.array(load_world('two_walls').start[:2])
        driven = np.linalg.norm(truth[:2] - start)
        assert driven > 0.5
        assert np.linalg.norm(estimate[:2] - start) == pytest.approx(1.05 * driven, rel=0.02)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()


CHANGING_CORRIDOR = """name: changing_corridor
bounds: [0.0, 0.0, 6.0, 3.0]
wall_thickness: 0.1
walls: []
robot: {radius: 0.2}
start: [1.0, 1.5, 0.0]
goal: [5.0, 1.5]
sensor: {range: 3.0, fov_deg: 360, beams: 360}
doors:
  - {wall: [3.0, 0.0, 3.0, 3.0], open_at: [[0.0, 1.0]]}
moving:
  - {radius: 0.2, speed: 0.5, waypoints: [[1.0, 0.3], [1.0, 2.7], [0.5, 2.7]]}
"""


def test_a_changing_world_is_scanned_drawn_and_its_strikes_counted(rig, spin_until, tmp_path):
    """A door that shuts at 1 s and a disc that runs into the standing robot at about 1.6 s."""
    world_file = tmp_path / 'changing.yaml'
    world_file.write_text(CHANGING_CORRIDOR)
    simulator, probe, executor = rig(answer=forward(0.0), world=str(world_file), lockstep=True)
    changing, struck = [], []
    probe.create_subscription(MarkerArray, 'changing', changing.append, 100)
    probe.create_subscription(UInt32, 'struck', struck.append, LATCHED)
    assert spin_until(executor, lambda: probe.has_scans(25) and len(changing) >= 25, WAIT_S)
    ahead = [float(scan.ranges[len(scan.ranges) // 2]) for scan in probe.scans]
    stamps = probe.scan_times()
    assert all(r == math.inf for r, t in zip(ahead, stamps) if t < 1.0)
    assert all(r == pytest.approx(1.95) for r, t in zip(ahead, stamps) if 1.0 <= t <= 1.5)
    first, shut = changing[0].markers, changing[15].markers
    assert first[0].action == first[0].DELETEALL
    assert [m.type for m in first[1:]] == [first[0].SPHERE_LIST]  # the disc only
    assert {m.type for m in shut[1:]} == {shut[0].LINE_LIST, shut[0].SPHERE_LIST}
    assert conv.count_from_message(struck[-1]) >= 1
    assert conv.count_from_message(probe.collisions[-1]) == 0
