"""
Evolutionary harmonic potential fields (EHPF) for ROS 2.

The algorithm modules (world, grid, field, local_problem, projection, evolution, physics) are
plain Python over numpy and import no ROS; the nodes under ``ehpf_ros.nodes`` wrap them.
"""
