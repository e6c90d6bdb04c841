"""Launch-free tests of the optimiser node on a private context, fed by a planner stand-in."""

import dataclasses
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path as FilePath

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from scipy import ndimage
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, qos_profile_sensor_data,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import LaserScan

from ehpf_ros.learning.memory import load_memory, Memory, save_memory
from ehpf_ros.learning.routes import Mode, resample, route_is_safe
from ehpf_ros.learning.sensed_map import CellState, SensedMap
from ehpf_ros.nodes import conversions as conv, optimiser as optimiser_module
from ehpf_ros.nodes.memory_keeper import EVOLVING
from ehpf_ros.nodes.optimiser import Optimiser
from ehpf_ros.nodes.qos import LATCHED, SENSOR_SOURCE
from ehpf_ros.nodes.scan_mapper import SCANS_WAITING
from ehpf_ros.planning.status import PlannerState, PlannerStatus
from ehpf_ros.sim.physics import beam_increment, Lidar, WallGeometry
from ehpf_ros.world.frames import compose
from ehpf_ros.world.model import load_world, path_length

pytestmark = pytest.mark.ros

ROOT = FilePath(__file__).resolve().parent.parent
WAIT_S = 20.0  # [s] generous bound of every wait
SCAN_PERIOD_S = 0.1  # [s] simulated time between synthetic scans
SCAN_STEP_M = 0.25  # [m] travelled between synthetic scans
WORLD = load_world('two_walls')
START, GOAL = np.array(WORLD.start[:2]), np.array(WORLD.goal)
FAST_GA = {'ga_generations': 15}  # the GA's own effect is tested in test_evolution.py
# Attempt 1: towards the gap above wall 1, back from that dead end, then the long way round.
LONG_WAY = np.array([[8.75, 7.9], [7.6, 8.3], [6.4, 8.6], [7.4, 8.2], [8.5, 7.2],
                     [8.7, 5.6], [8.6, 4.4], [6.5, 2.8], [3.4, 0.4], [2.4, 0.4],
                     [1.01, 1.35]])
# Attempt 2: round the lower end of wall 1, between the walls, round the upper end of wall 2.
BETWEEN = np.array([[8.75, 7.9], [8.45, 4.45], [1.2, 3.95], [0.42, 3.5], [0.45, 3.0],
                    [1.01, 1.35]])


def wire(msg):
    """Return a message as a subscriber receives it (float32 fields rounded)."""
    return deserialize_message(serialize_message(msg), type(msg))


class Drive:
    """A synthetic attempt: poses every SCAN_STEP_M facing the way ahead, their scans."""

    lidar = Lidar(WORLD.sensor, WallGeometry.of(WORLD.segments(include_bounds=True),
                                                WORLD.wall_thickness_m / 2))

    def __init__(self, path, first_stamp_s):
        points = resample(path, SCAN_STEP_M)
        heading = np.arctan2(*np.diff(points, axis=0)[:, ::-1].T)
        self.path = np.asarray(path, dtype=float)
        self.poses = np.column_stack([points, np.append(heading, heading[-1])])
        self.stamps = first_stamp_s + SCAN_PERIOD_S * np.arange(len(points))
        self.end_s = float(self.stamps[-1])

    def messages(self, index):
        """Return (odom, scan) of pose ``index``, the odom of the same stamp first."""
        pose, stamp = self.poses[index], float(self.stamps[index])
        odom = conv.odometry_message(pose, np.zeros(3), stamp)
        scan = conv.laser_scan_message(
            self.lidar.scan(pose), stamp, 'base_scan', float(self.lidar.angles[0]),
            beam_increment(WORLD.sensor), self.lidar.range_min_m, self.lidar.range_max_m)
        return odom, scan


class PlannerStandIn(Node):
    """Publishes what the planner and the simulator would; records the evolved paths."""

    def __init__(self, context, namespace):
        super().__init__('planner_stand_in', context=context, namespace=namespace)
        self.odom_pub = self.create_publisher(Odometry, 'odom', 10)
        self.scan_pub = self.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)
        self.path_pub = self.create_publisher(Path, 'ehpf/path', 10)
        self.points_pub = self.create_publisher(PoseArray, 'ehpf/projected_points', 10)
        self.status_pub = self.create_publisher(DiagnosticArray, 'ehpf/status', 10)
        self.routes = []
        self.create_subscription(Path, 'ehpf/evolved_path', self.routes.append, LATCHED)
        self.scans_sent = []  # the (odom, scan) pairs as the optimiser receives them

    def connected(self):
        """Tell whether an optimiser listens on every topic this node publishes."""
        return all(pub.get_subscription_count() > 0 for pub in (
            self.odom_pub, self.scan_pub, self.path_pub, self.points_pub, self.status_pub))

    def status(self, state, attempt, stamp_s):
        """Publish a planner status."""
        self.status_pub.publish(conv.status_message(PlannerStatus(state, attempt, stamp_s,
                                                                  attempts=3)))

    def attempt_data(self, path, points, stamp_s):
        """Publish the driven path (resampled at 5 cm) and the projected points."""
        self.path_pub.publish(conv.path_message(resample(path, 0.05), stamp_s))
        self.points_pub.publish(conv.pose_array_message(points, stamp_s))


@pytest.fixture
def rig(ros_context, ros_namespace, tmp_path, spin_until):
    """Build optimisers and stand-ins on one executor; tear all down (in reverse)."""
    executor = SingleThreadedExecutor(context=ros_context)
    nodes = []

    class Rig:
        memory_file = tmp_path / 'memory.json'

        def add(self, node):
            nodes.append(node)
            executor.add_node(node)
            return node

        def optimiser(self, namespace=ros_namespace, memory_file=None, **overrides):
            parameters = {'memory_file': str(memory_file or self.memory_file), **FAST_GA,
                          **overrides}
            return self.add(Optimiser(context=ros_context, namespace=namespace,
                                      parameter_overrides=[Parameter(k, value=v)
                                                           for k, v in parameters.items()]))

        def stand_in(self, namespace=ros_namespace):
            return self.add(PlannerStandIn(ros_context, namespace))

        def remove(self, node):
            executor.remove_node(node)
            nodes.remove(node)
            node.destroy_node()

        def spin(self, predicate, timeout_s=WAIT_S):
            return spin_until(executor, predicate, timeout_s)

        def scans(self, optimiser, planner, drive, indices):
            """Send the scans of ``indices``, each answered before the next (as lockstep)."""
            assert self.spin(planner.connected)
            for index in indices:
                odom, scan = drive.messages(index)
                count = optimiser.mapper.scans_integrated
                if index % 7 == 3:  # now and then the scan overtakes its odometry
                    planner.scan_pub.publish(scan)
                    self.spin(lambda: False, 0.02)
                    assert optimiser.mapper.scans_integrated == count
                    planner.odom_pub.publish(odom)
                else:
                    planner.odom_pub.publish(odom)
                    planner.scan_pub.publish(scan)
                assert self.spin(lambda: optimiser.mapper.scans_integrated > count)
                planner.scans_sent.append((wire(odom), wire(scan)))

        def attempt(self, optimiser, planner, drive, number, indices=None):
            """Drive an attempt, publish its end and return the evolved path that follows."""
            indices = range(len(drive.poses)) if indices is None else indices
            self.scans(optimiser, planner, drive, indices)
            if indices[-1] != len(drive.poses) - 1:
                return None
            routes = len(planner.routes)
            # The status first: the optimiser waits for the path and points of its stamp.
            planner.status(PlannerState.GOAL_REACHED, number, drive.end_s)
            self.spin(lambda: False, 0.3)
            assert len(planner.routes) == routes
            planner.attempt_data(drive.path, drive.path[1:-1], drive.end_s)
            assert self.spin(lambda: len(planner.routes) > routes)
            return planner.routes[-1]

    yield Rig()
    executor.shutdown()
    for node in reversed(nodes):
        node.destroy_node()


def expected_map(planner):
    """Return the map the scans sent make, built here from the messages as received."""
    sensed = SensedMap.for_world(WORLD)
    for odom, scan in planner.scans_sent:
        pose = conv.pose_from_odometry(odom)
        sensed.add_scan(pose[:2], pose[2] + conv.scan_angles(scan), conv.ranges_from_scan(scan),
                        scan.range_max)
    return sensed


@pytest.mark.parametrize('mode', ['explore', 'conservative'])
def test_an_attempt_end_brings_a_shorter_safe_route_stamped_with_the_status(rig, mode):
    """The scans build the map; the route runs start to goal, safely, shorter than attempt 1."""
    optimiser, planner = rig.optimiser(mode=mode), rig.stand_in()
    drive = Drive(LONG_WAY, 0.0)
    half = len(drive.poses) // 2
    rig.scans(optimiser, planner, drive, range(half))
    planner.attempt_data(drive.path[:4], drive.path[1:3], float(drive.stamps[half - 1]))
    route_msg = rig.attempt(optimiser, planner, drive, 1, range(half, len(drive.poses)))

    sensed = expected_map(planner)
    assert optimiser.memory.sensed_map == sensed
    assert sensed.counts()['occupied'] > 500
    route = conv.points_from_path(route_msg)
    assert route_msg.header.stamp == conv.stamp_from_seconds(drive.end_s)
    assert route_msg.header.frame_id == 'odom'
    np.testing.assert_allclose(route[0], START, atol=1e-12)
    np.testing.assert_allclose(route[-1], GOAL, atol=1e-12)
    assert route_is_safe(route, sensed, WORLD.robot_radius_m, mode)
    assert path_length(route) < 0.8 * path_length(LONG_WAY)
    assert len(planner.routes) == 1

    saved = load_memory(rig.memory_file, 'two_walls', mode).memory
    assert saved.sensed_map == sensed
    assert len(saved.attempts) == 1 and saved.current is None
    np.testing.assert_array_equal(saved.attempts[0].driven_path, resample(LONG_WAY, 0.05))
    np.testing.assert_array_equal(saved.attempts[0].projected_points, LONG_WAY[1:-1])
    np.testing.assert_array_equal(saved.last_route.via_points, route)

    # The same status again (the planner repeats itself) evolves nothing new.
    planner.status(PlannerState.GOAL_REACHED, 1, drive.end_s + SCAN_PERIOD_S)
    rig.spin(lambda: False, 0.3)
    assert len(planner.routes) == 1 and len(optimiser.memory.attempts) == 1


def test_a_late_subscriber_still_gets_the_route(rig, ros_context, ros_namespace):
    """The evolved path is transient local: a node created after it was sent receives it."""
    optimiser, planner = rig.optimiser(), rig.stand_in()
    drive = Drive(LONG_WAY, 0.0)
    sent = rig.attempt(optimiser, planner, drive, 1)
    late = rig.add(Node('late_planner', context=ros_context, namespace=ros_namespace))
    received = []
    late.create_subscription(Path, 'ehpf/evolved_path', received.append, LATCHED)
    assert rig.spin(lambda: received)
    assert len(received) == 1
    assert received[0].header.stamp == sent.header.stamp
    np.testing.assert_array_equal(conv.points_from_path(received[0]),
                                  conv.points_from_path(sent))


def test_a_restart_mid_run_evolves_the_same_route(rig, ros_namespace, tmp_path):
    """Destroyed in the middle of attempt 2 and rebuilt, it ends with the uninterrupted route."""
    first, second = Drive(LONG_WAY, 0.0), Drive(BETWEEN, 60.0)

    whole_ns = f'{ros_namespace}_whole'
    optimiser, planner = rig.optimiser(whole_ns, tmp_path / 'whole.json'), rig.stand_in(whole_ns)
    whole = [rig.attempt(optimiser, planner, first, 1),
             rig.attempt(optimiser, planner, second, 2)]

    optimiser = rig.optimiser(save_every_scans=10)
    planner = rig.stand_in()
    assert rig.attempt(optimiser, planner, first, 1).header == whole[0].header
    # Stop after a periodic save (every 10 scans counted since start-up), path half sent.
    split = 20 - len(first.poses) % 10
    rig.scans(optimiser, planner, second, range(split))
    assert optimiser.mapper.scans_integrated % 10 == 0
    planner.attempt_data(second.path[:3], second.path[1:2], float(second.stamps[split - 1]))
    assert rig.spin(lambda: optimiser.memory.current is not None
                    and len(optimiser.memory.current.driven_path)
                    and len(optimiser.memory.current.projected_points))
    on_disk = load_memory(rig.memory_file, 'two_walls', 'explore').memory
    assert on_disk.sensed_map == optimiser.memory.sensed_map  # the periodic save
    rig.remove(optimiser)
    saved = load_memory(rig.memory_file, 'two_walls', 'explore').memory
    np.testing.assert_array_equal(saved.current.driven_path, resample(second.path[:3], 0.05))

    routes = len(planner.routes)
    restarted = rig.optimiser(save_every_scans=10)
    # It republishes the last route at once, with the stamp of the status it answered.
    assert rig.spin(lambda: len(planner.routes) > routes)
    assert planner.routes[-1].header == whole[0].header
    np.testing.assert_array_equal(conv.points_from_path(planner.routes[-1]),
                                  conv.points_from_path(whole[0]))
    assert restarted.memory.sensed_map == saved.sensed_map
    resumed = rig.attempt(restarted, planner, second, 2, range(split, len(second.poses)))

    assert resumed.header == whole[1].header
    np.testing.assert_array_equal(conv.points_from_path(resumed),
                                  conv.points_from_path(whole[1]))
    assert restarted.memory.sensed_map == expected_map(planner)
    assert len(restarted.memory.attempts) == 2


def test_a_kill_while_evolving_loses_neither_the_attempt_nor_its_route(
        rig, ros_namespace, tmp_path, monkeypatch):
    """The file a kill -9 leaves mid-evolution holds the attempt; restarted, the same route."""
    drive = Drive(LONG_WAY, 0.0)
    whole_ns = f'{ros_namespace}_whole'
    optimiser, planner = rig.optimiser(whole_ns, tmp_path / 'whole.json'), rig.stand_in(whole_ns)
    whole = rig.attempt(optimiser, planner, drive, 1)

    killed = tmp_path / 'killed.json'
    evolve = optimiser_module.evolve_route

    def copy_then_evolve(*args, **kwargs):
        shutil.copy(rig.memory_file, killed)  # what a kill -9 during the evolution leaves
        return evolve(*args, **kwargs)
    monkeypatch.setattr(optimiser_module, 'evolve_route', copy_then_evolve)
    rig.attempt(rig.optimiser(), rig.stand_in(), drive, 1)
    monkeypatch.setattr(optimiser_module, 'evolve_route', evolve)
    left = load_memory(killed, 'two_walls', 'explore').memory
    assert len(left.attempts) == 1 and left.status.endswith(EVOLVING)
    np.testing.assert_array_equal(left.attempts[0].driven_path, resample(LONG_WAY, 0.05))

    restarted_ns = f'{ros_namespace}_restarted'
    planner = rig.stand_in(restarted_ns)
    restarted = rig.optimiser(restarted_ns, killed)
    assert rig.spin(lambda: planner.routes)
    rig.spin(lambda: False, 0.3)
    assert len(planner.routes) == 1 and planner.routes[0].header == whole.header
    np.testing.assert_array_equal(conv.points_from_path(planner.routes[0]),
                                  conv.points_from_path(whole))
    saved = load_memory(killed, 'two_walls', 'explore').memory
    assert saved.status == restarted.memory.status and not saved.status.endswith(EVOLVING)
    np.testing.assert_array_equal(saved.last_route.via_points, conv.points_from_path(whole))


def test_a_remembered_route_that_fails_the_check_is_not_republished(rig):
    """On start-up the last route is checked on the remembered map like every route sent."""
    optimiser, planner = rig.optimiser(), rig.stand_in()
    sent = rig.attempt(optimiser, planner, Drive(LONG_WAY, 0.0), 1)
    rig.remove(optimiser)
    loaded = load_memory(rig.memory_file, 'two_walls', 'explore').memory
    assert loaded.last_route is not None
    # Straight from start to goal: through wall 1, which attempt 1 saw.
    through = np.array([START, GOAL])
    assert not route_is_safe(through, loaded.sensed_map, WORLD.robot_radius_m, Mode.EXPLORE,
                             0.05)
    loaded.last_route = dataclasses.replace(loaded.last_route, via_points=through)
    save_memory(loaded, rig.memory_file)

    routes = len(planner.routes)
    restarted = rig.optimiser()
    rig.spin(lambda: False, 1.0)
    assert len(planner.routes) == routes and planner.routes[-1] is not None
    assert restarted.memory.last_route is None
    assert planner.routes[-1].header == sent.header  # only attempt 1's own answer


def test_a_corrupt_memory_file_is_moved_aside_and_reported(rig, ros_context, ros_namespace):
    """The bad file is renamed (content intact), the log names it, and the node works."""
    rig.memory_file.write_text('{"format": "ehpf_ros.optimiser_memory", "version": 1, ')
    logs = []
    listener = rig.add(Node('log_listener', context=ros_context, namespace=ros_namespace))
    listener.create_subscription(Log, '/rosout', logs.append, QoSProfile(
        depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    optimiser, planner = rig.optimiser(), rig.stand_in()

    moved = sorted(rig.memory_file.parent.glob('memory.json.corrupt-*'))
    assert len(moved) == 1 and optimiser.memory_load.moved_to == moved[0]
    assert moved[0].read_text().startswith('{"format": "ehpf_ros.optimiser_memory"')
    assert not rig.memory_file.exists()

    def reported():
        return [m for m in logs if str(moved[0]) in m.msg]
    assert rig.spin(reported)
    assert reported()[0].level == Log.ERROR and 'corrupt' in reported()[0].msg

    # A short attempt at the start: explore mode crosses the unknown to the goal.
    drive = Drive(np.array([START, START + [-0.5, -0.3]]), 0.0)
    route = conv.points_from_path(rig.attempt(optimiser, planner, drive, 1))
    np.testing.assert_allclose([route[0], route[-1]], [START, GOAL], atol=1e-12)
    assert json.loads(rig.memory_file.read_text())['attempts'][0]['reached_goal'] is True


def test_a_memory_file_of_another_map_geometry_is_moved_aside(rig):
    """A memory whose map has another resolution is foreign: renamed, never overwritten."""
    save_memory(Memory('two_walls', Mode.EXPLORE, SensedMap.for_world(WORLD, 0.1)),
                rig.memory_file)
    optimiser = rig.optimiser()
    moved = sorted(rig.memory_file.parent.glob('memory.json.foreign-*'))
    assert len(moved) == 1 and optimiser.memory_load.moved_to == moved[0]
    message = optimiser.memory_load.message
    assert '(95, 100) cells of 0.1 m' in message and str(moved[0]) in message
    assert load_memory(moved[0]).memory.sensed_map.grid.resolution == 0.1
    assert optimiser.memory.sensed_map.grid.resolution == 0.05
    assert optimiser.memory.attempts == [] and not rig.memory_file.exists()


def test_a_new_run_adds_its_attempts_to_the_memory(rig):
    """When sim time starts again (the whole system restarted), attempt 1 counts anew."""
    optimiser, planner = rig.optimiser(), rig.stand_in()
    short = np.array([START, START + [-0.5, -0.3]])
    rig.attempt(optimiser, planner, Drive(short, 50.0), 1)
    planner.status(PlannerState.WAITING, 1, 0.0)
    rig.attempt(optimiser, planner, Drive(short[::-1], 0.0), 1)
    assert len(planner.routes) == 2 and len(optimiser.memory.attempts) == 2
    assert planner.routes[-1].header.stamp == conv.stamp_from_seconds(
        Drive(short[::-1], 0.0).end_s)
    np.testing.assert_array_equal(optimiser.memory.attempts[1].driven_path,
                                  resample(short[::-1], 0.05))


def test_without_the_attempt_data_it_evolves_after_the_timeout(rig):
    """Path and points never come: after attempt_data_timeout_s it evolves from the map."""
    optimiser, planner = rig.optimiser(attempt_data_timeout_s=0.5), rig.stand_in()
    drive = Drive(np.array([START, START + [-0.5, -0.3]]), 0.0)
    rig.scans(optimiser, planner, drive, range(len(drive.poses)))
    planner.status(PlannerState.UNREACHABLE, 1, drive.end_s)
    rig.spin(lambda: False, 0.3)
    assert planner.routes == []
    assert rig.spin(lambda: planner.routes, 5.0)
    assert planner.routes[0].header.stamp == conv.stamp_from_seconds(drive.end_s)
    attempt = optimiser.memory.attempts[0]
    assert not attempt.reached_goal and len(attempt.driven_path) == 0


def test_an_out_of_range_parameter_fails_the_construction(ros_context, ros_namespace,
                                                          tmp_path):
    """A crossover probability above 1 is refused by its declared range."""
    with pytest.raises(InvalidParameterValueException, match='ga_crossover'):
        Optimiser(context=ros_context, namespace=ros_namespace, parameter_overrides=[
            Parameter('ga_crossover', value=1.5),
            Parameter('memory_file', value=str(tmp_path / 'm.json'))])


@pytest.mark.parametrize('parameter, says', [
    ('mode:=fast', ["mode 'fast'", 'conservative', 'explore']),
    ('world:=nope', ["world 'nope'", 'two_walls'])])
def test_an_invalid_mode_or_world_ends_main_with_exit_code_1(parameter, says, tmp_path):
    """`python -m ehpf_ros.nodes.optimiser -p mode:=fast` says why, exits 1, writes nothing."""
    memory_file = tmp_path / 'memory.json'
    done = subprocess.run(
        [sys.executable, '-m', 'ehpf_ros.nodes.optimiser', '--ros-args', '-p', parameter,
         '-p', f'memory_file:={memory_file}'],
        cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert 'cannot start' in done.stderr
    for text in says:
        assert text in done.stderr
    assert not list(tmp_path.iterdir())


def mounted_scan(pose, stamp_s, mount):
    """Return the scan of a laser at ``mount`` (x, y, yaw) on the base at ``pose``."""
    laser = compose(pose, mount)
    return conv.laser_scan_message(
        Drive.lidar.scan(laser), stamp_s, 'laser', float(Drive.lidar.angles[0]),
        beam_increment(WORLD.sensor), Drive.lidar.range_min_m, Drive.lidar.range_max_m)


def test_scans_between_odometry_and_off_centre_build_the_same_map(rig, tmp_path, ros_namespace):
    """Odometry 20 ms either side of each scan, a laser mounted backwards: the same map."""
    drive = Drive(LONG_WAY[:4], 0.0)
    mount = (0.06, 0.02, np.pi)
    maps = {}
    for name, overrides in (('paired', {}),
                            ('mounted', dict(laser_x_m=mount[0], laser_y_m=mount[1],
                                             laser_yaw_rad=mount[2])),
                            ('mount unknown', {})):
        namespace = f'{ros_namespace}_{len(maps)}'
        optimiser = rig.optimiser(namespace, tmp_path / f'{len(maps)}.json', **overrides)
        planner = rig.stand_in(namespace)
        assert rig.spin(planner.connected)
        for index, (pose, stamp) in enumerate(zip(drive.poses, drive.stamps)):
            count = optimiser.mapper.scans_integrated
            if name == 'paired':
                odom, scan = drive.messages(index)
                planner.odom_pub.publish(odom)
            else:
                scan = mounted_scan(pose, float(stamp), mount)
                planner.scan_pub.publish(scan)  # before any odometry of its instant
                for offset in (-0.02, 0.02):
                    planner.odom_pub.publish(conv.odometry_message(
                        pose, np.zeros(3), float(stamp) + offset, 'odom', 'base_footprint'))
            if name == 'paired':
                planner.scan_pub.publish(scan)
            assert rig.spin(lambda: optimiser.mapper.scans_integrated > count)
        maps[name] = optimiser.memory.sensed_map
        rig.remove(planner)
        rig.remove(optimiser)

    def agreement(a, b):
        """Return the share of a's occupied and free cells that b holds within a cell."""
        shares = []
        for mask_a, mask_b in ((a.occupied, b.occupied), (a.free, b.free)):
            near_b = ndimage.binary_dilation(mask_b, structure=np.ones((3, 3)))
            shares.append(float((mask_a & near_b).sum() / mask_a.sum()))
        return shares

    paired = maps['paired']
    assert paired.occupied.sum() > 100 and paired.free.sum() > 1000
    occupied, free = agreement(paired, maps['mounted'])
    print(f'\nmounted laser between odometry: {occupied:.3f} of the occupied cells and '
          f'{free:.3f} of the free ones as with paired odometry')
    assert occupied >= 0.95 and free >= 0.95
    occupied, free = agreement(paired, maps['mount unknown'])
    assert occupied < 0.5  # the same scans placed without their mount: another map


def optimiser_with_odometry(rig):
    """Return an optimiser, a planner stand-in and its drive, once the first odometry is in."""
    optimiser, planner = rig.optimiser(), rig.stand_in()
    assert rig.spin(planner.connected)
    drive = Drive(LONG_WAY, 0.0)
    odom, _ = drive.messages(0)
    planner.odom_pub.publish(odom)
    assert rig.spin(lambda: len(optimiser.mapper.poses))
    return optimiser, planner, drive


def test_a_scan_that_finds_no_pose_is_left_out_and_counted(rig):
    """Scans far ahead of the odometry wait; past SCANS_WAITING the oldest is counted out."""
    optimiser, planner, drive = optimiser_with_odometry(rig)
    # 1 s and more after the only odometry: beyond max_pose_extrapolation_s (0.1 s).
    _, scan = drive.messages(1)
    for k in range(SCANS_WAITING + 1):
        scan.header.stamp = conv.stamp_from_seconds(1.0 + 0.1 * k)
        planner.scan_pub.publish(scan)
        rig.spin(lambda: False, 0.01)  # a burst beyond the queue's depth would lose some
    assert rig.spin(lambda: optimiser.mapper.scans_left_out == 1)
    rig.spin(lambda: False, 0.3)
    assert optimiser.mapper.scans_left_out == 1 and optimiser.mapper.scans_integrated == 0
    assert optimiser.memory.sensed_map.counts()['occupied'] == 0


def test_a_scan_whose_ranges_disagree_with_its_angles_is_left_out_and_counted(rig):
    """One beam short of what angle_min, angle_max and the increment declare: not mapped."""
    optimiser, planner, drive = optimiser_with_odometry(rig)
    _, scan = drive.messages(0)
    scan.ranges = list(scan.ranges)[:-1]
    planner.scan_pub.publish(scan)
    assert rig.spin(lambda: optimiser.mapper.scans_left_out == 1)
    assert optimiser.mapper.scans_integrated == 0
    assert optimiser.memory.sensed_map.counts()['occupied'] == 0
    _, scan = drive.messages(0)  # the same scan whole is mapped
    planner.scan_pub.publish(scan)
    assert rig.spin(lambda: optimiser.mapper.scans_integrated == 1)
    assert optimiser.mapper.scans_left_out == 1


@pytest.mark.parametrize('lockstep', [True, False])
def test_in_lockstep_the_scans_and_the_odometry_are_taken_reliably(rig, lockstep):
    """In lockstep none may be lost: a scan missing from the map changes the routes."""
    optimiser = rig.optimiser(lockstep=lockstep)
    wanted = ReliabilityPolicy.RELIABLE if lockstep else ReliabilityPolicy.BEST_EFFORT
    taken = {sub.topic_name.rsplit('/', 1)[-1]: sub.qos_profile.reliability
             for sub in optimiser.subscriptions}
    assert (taken['odom'], taken['scan']) == (wanted, wanted)


def test_scans_are_taken_best_effort_and_heard_from_either_kind_of_publisher(
        rig, ros_context, ros_namespace):
    """A best-effort subscription: a reliable publisher (the simulator's) and a best-effort one."""
    optimiser = rig.optimiser()
    subscribed = [info for info in optimiser.get_subscriptions_info_by_topic(
        optimiser.resolve_topic_name('scan')) if info.node_name == 'optimiser']
    assert [info.qos_profile.reliability for info in subscribed] == [
        ReliabilityPolicy.BEST_EFFORT]
    drive = Drive(LONG_WAY, 0.0)
    source = rig.add(Node('reliable_source', context=ros_context, namespace=ros_namespace))
    reliable = source.create_publisher(LaserScan, 'scan', SENSOR_SOURCE)
    planner = rig.stand_in()
    assert rig.spin(lambda: planner.connected() and reliable.get_subscription_count() > 0)
    for index, publisher in enumerate((planner.scan_pub, reliable)):
        odom, scan = drive.messages(index)
        planner.odom_pub.publish(odom)
        publisher.publish(scan)
        assert rig.spin(lambda: optimiser.mapper.scans_integrated == index + 1)


def test_a_sparse_scan_is_mapped_only_as_far_as_its_beams_sweep(rig):
    """
    12 beams, 30 degrees apart: the map takes their wedges free out to 0.76 m, not 1.5 m.

    Out to where the gap between two beams is the robot's diameter, as the planner plans
    (:meth:`ehpf_ros.world.model.Sensor.swept_range_m`); farther, a post could stand unseen
    between two beams.
    """
    optimiser, planner, drive = optimiser_with_odometry(rig)
    _, scan = drive.messages(0)
    increment = 2.0 * math.pi / 12
    sparse = conv.laser_scan_message(np.full(12, np.inf), conv.seconds_from_stamp(
        scan.header.stamp), 'base_scan', -math.pi, increment, 0.02, WORLD.sensor.range_m)
    planner.scan_pub.publish(sparse)
    assert rig.spin(lambda: optimiser.mapper.scans_integrated == 1)
    sensed = optimiser.memory.sensed_map
    free = sensed.grid.centre_of(np.argwhere(sensed.state == CellState.FREE))
    reach = np.linalg.norm(free - drive.poses[0][:2], axis=1).max()
    swept = 2.0 * WORLD.robot_radius_m / increment
    assert swept < WORLD.sensor.range_m - 0.5
    assert swept - 0.1 < reach <= swept + sensed.grid.resolution
