"""The ``simulator`` node's parameters: their table, the faults among them, the start pose."""

from __future__ import annotations

import math

from ehpf_ros.nodes.parameters import Setting

SETTINGS = {
    'world': Setting('two_walls', 'world: a name under config/worlds/ or a path to a YAML file'),
    'map_frame': Setting('map', 'frame of the world file: the ground truth and the walls'),
    'odom_frame': Setting('odom', 'frame of the odometry, continuous across resets (REP 105)'),
    'base_frame': Setting('base_link', 'frame of the robot, its centre (the odometry\'s child)'),
    'scan_frame': Setting('base_scan', 'frame of the scans, at the base\'s centre'),
    'physics_rate_hz': Setting(100.0, 'physics steps per simulated second [Hz]', 20.0, 1000.0),
    'scan_rate_hz': Setting(10.0, 'scans per simulated second [Hz]', 0.5, 100.0),
    # Above the scan rate, a consumer that takes one message a topic per executor wait (as
    # rclpy does) while it answers every scan falls behind on odom and loses some.
    'odom_rate_hz': Setting(10.0, 'odometry and /clock messages per simulated second [Hz], '
                            'always also at every scan', 1.0, 1000.0),
    'real_time_factor': Setting(1.0, 'simulated seconds per wall second (an upper bound in '
                                'lockstep)', 0.01, 1000.0, live=True),
    'range_noise_std_m': Setting(0.0, 'standard deviation of the Gaussian range noise [m]',
                                 0.0, 1.0, live=True),
    'dropout_probability': Setting(0.0, 'probability that a beam reads NaN', 0.0, 1.0,
                                   live=True),
    'spurious_probability': Setting(0.0, 'probability that a beam reads a spurious return, '
                                    'anywhere short of what it would have seen (dust, a glint)',
                                    0.0, 1.0, live=True),
    'max_linear_speed_mps': Setting(0.5, 'largest linear speed of the robot [m/s]', 0.0, 2.0,
                                    live=True),
    'max_angular_speed_radps': Setting(2.0, 'largest turn rate of the robot [rad/s]', 0.0, 10.0,
                                       live=True),
    'max_linear_accel_mps2': Setting(2.0, 'largest linear acceleration [m/s^2]', 0.01, 100.0,
                                     live=True),
    'max_angular_accel_radps2': Setting(6.0, 'largest angular acceleration [rad/s^2]', 0.01,
                                        1000.0, live=True),
    'holonomic': Setting(False, 'obey Twist.linear.y too (sideways motion)', live=True),
    'cmd_timeout_s': Setting(0.5, 'simulated seconds without cmd_vel after which the robot '
                             'stops [s]', 0.01, 3600.0, live=True),
    'odom_noise_std_m': Setting(0.0, 'standard deviation of the white Gaussian noise on the '
                                'odometry\'s x and y, per message [m]', 0.0, 1.0, live=True),
    'odom_noise_std_rad': Setting(0.0, 'standard deviation of the white Gaussian noise on the '
                                  'odometry\'s yaw, per message [rad]', 0.0, 1.0, live=True),
    'odom_scale_error': Setting(0.0, 'relative error of the distance the odometry counts (0.02: '
                                '2 % more than driven) [fraction]', -0.5, 0.5, live=True),
    'odom_yaw_drift_rad_per_m': Setting(0.0, 'heading error the odometry gains per metre driven '
                                        '[rad/m]', -1.0, 1.0, live=True),
    'scan_loss_probability': Setting(0.0, 'probability that a scan is lost on the way to every '
                                     'consumer (not published)', 0.0, 1.0, live=True),
    'cmd_vel_loss_probability': Setting(0.0, 'probability that a cmd_vel is lost on the way (not '
                                        'obeyed)', 0.0, 1.0, live=True),
    'scan_latency_s': Setting(0.0, 'simulated time from a scan\'s instant (its stamp) to its '
                              'publication, a lidar\'s own delay, in whole physics steps [s]',
                              0.0, 1.0, live=True),
    'seed': Setting(0, 'seed of the range noise, dropout, odometry errors and message losses',
                    0, 2 ** 31 - 1),
    'start_time_s': Setting(0.0, 'simulated time the node starts at [s] (a restarted simulator '
                            'goes on from where time stood)', 0.0, 1e9),
    'start_pose': Setting('', "pose the robot starts in, 'x y yaw' [m m rad] in map_frame; "
                          "empty: the world's start (where every reset puts it)"),
    'lockstep': Setting(False, 'after each scan, hold simulated time until a cmd_vel arrives'),
    'lockstep_timeout_s': Setting(5.0, 'wall seconds a lockstep scan waits for its cmd_vel '
                                  'before going on with a warning [s]', 0.1, 3600.0, live=True),
}


FAULT_SETTINGS = ('odom_noise_std_m', 'odom_noise_std_rad', 'odom_scale_error',
                  'odom_yaw_drift_rad_per_m', 'scan_loss_probability', 'cmd_vel_loss_probability',
                  'scan_latency_s')


def parse_start_pose(text: str, bounds) -> tuple[float, float, float] | None:
    """Return the start_pose parameter's (x, y, yaw), None when empty; refuse a bad one."""
    if not text.strip():
        return None
    try:
        pose = [float(v) for v in text.split()]
    except ValueError:
        pose = []
    if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
        raise ValueError(f"parameter start_pose must be empty or 'x y yaw', three finite "
                         f'numbers [m m rad], got {text!r}')
    x0, y0, x1, y1 = bounds
    if not (x0 < pose[0] < x1 and y0 < pose[1] < y1):
        raise ValueError(f'parameter start_pose {text!r} lies outside the world\'s bounds '
                         f'{bounds}')
    return tuple(pose)
