"""The thin rclpy nodes of ehpf_ros: they convert messages and call the ROS-free core."""
