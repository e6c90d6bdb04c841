"""
Start the simulator, the planner and the optimiser with one parameters file (Jazzy workspace).

    ros2 launch ehpf_ros ehpf.launch.py world:=house rviz:=true namespace:=robot1

Planner and optimiser take the simulator's ground truth (``ground_truth/odom``, frame ``map``):
every attempt starts at the world file's start in that frame, while the simulator's ``odom``
goes on across resets (REP 105). On a robot of your own, remap ``odom`` to its odometry (one
attempt) or to a localiser's map-frame odometry, and set ``odom_frame`` to that frame.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

GROUND_TRUTH = [('odom', 'ground_truth/odom')]


def generate_launch_description():
    """Describe the three EHPF nodes, sharing the world and simulated time, and RViz."""
    share = Path(get_package_share_directory('ehpf_ros'))
    params = LaunchConfiguration('params_file')
    world = LaunchConfiguration('world')
    namespace = LaunchConfiguration('namespace')
    common = [params, {'world': world, 'use_sim_time': True, 'odom_frame': 'map'}]
    return LaunchDescription([
        DeclareLaunchArgument('world', default_value='two_walls',
                              description='world name under config/worlds/ or a path'),
        DeclareLaunchArgument('params_file', default_value=str(share / 'config' / 'ehpf.yaml'),
                              description='parameters of the three nodes'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node and topic (RViz too)'),
        DeclareLaunchArgument('rviz', default_value='false', description='start RViz'),
        Node(package='ehpf_ros', executable='simulator', name='simulator', output='screen',
             namespace=namespace, parameters=[params, {'world': world}]),
        Node(package='ehpf_ros', executable='planner', name='planner', output='screen',
             namespace=namespace, parameters=common, remappings=GROUND_TRUTH),
        Node(package='ehpf_ros', executable='optimiser', name='optimiser', output='screen',
             namespace=namespace, parameters=common, remappings=GROUND_TRUTH),
        Node(package='rviz2', executable='rviz2', name='rviz2', output='log',
             namespace=namespace, arguments=['-d', str(share / 'config' / 'ehpf.rviz')],
             parameters=[{'use_sim_time': True}],
             condition=IfCondition(LaunchConfiguration('rviz'))),
    ])
