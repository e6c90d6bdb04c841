"""
Start the simulator, the planner and the optimiser with one parameters file (Jazzy workspace).

    ros2 launch ehpf_ros ehpf.launch.py world:=house rviz:=true
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Describe the three EHPF nodes, sharing the world and simulated time, and RViz."""
    share = Path(get_package_share_directory('ehpf_ros'))
    params = LaunchConfiguration('params_file')
    world = LaunchConfiguration('world')
    mode = LaunchConfiguration('mode')
    common = [params, {'world': world, 'mode': mode, 'use_sim_time': True}]
    return LaunchDescription([
        DeclareLaunchArgument('world', default_value='two_walls',
                              description='world name under config/worlds/ or a path'),
        DeclareLaunchArgument('mode', default_value='explore',
                              description="route evolution: 'explore' or 'conservative' "
                              '(planner and optimiser)'),
        DeclareLaunchArgument('params_file', default_value=str(share / 'config' / 'ehpf.yaml'),
                              description='parameters of the three nodes'),
        DeclareLaunchArgument('rviz', default_value='false', description='start RViz'),
        Node(package='ehpf_ros', executable='simulator', name='simulator', output='screen',
             parameters=[params, {'world': world}]),
        Node(package='ehpf_ros', executable='planner', name='planner', output='screen',
             parameters=common),
        Node(package='ehpf_ros', executable='optimiser', name='optimiser', output='screen',
             parameters=common),
        Node(package='rviz2', executable='rviz2', name='rviz2', output='log',
             arguments=['-d', str(share / 'config' / 'ehpf.rviz')],
             parameters=[{'use_sim_time': True}],
             condition=IfCondition(LaunchConfiguration('rviz'))),
    ])
