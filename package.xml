<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehpf_ros</name>
  <version>0.1.0</version>
  <description>
    Evolutionary harmonic potential fields (EHPF): a mobile robot that reaches a goal through
    unseen walls with local harmonic fields built on each scan, and shortens its route over
    attempts with genetic algorithms. Simulator, planner and optimiser nodes.
  </description>
  <maintainer email="ehpf-ros@example.org">ehpf_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Run dependencies: every third-party module ehpf_ros/ and launch/ import, by its rosdep
       key; test/test_package_xml.py keeps this list and the imports the same. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-deap</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-pymunk-pip</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- Optional: TF (map -> odom -> base_link, base_link -> base_scan; the scan's mount; the
       bag records /tf and /tf_static where tf2_msgs imports). -->
  <exec_depend>tf2_ros_py</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- Optional: `ros2 launch ehpf_ros ehpf.launch.py`. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- Not declared: qdldl, which rosdep has no key for; field.py falls back to SciPy's SuperLU
       without it (README: pip install qdldl). Nor rosbags, which rosdep has no key for either:
       only the experiment's bag option imports it, and says to pip install it when missing.
       Nor dask[distributed], which only the campaign command imports (the same way). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
