"""quad_trajectory. The node executables start through quad_core.environment.node_entry, which
checks the environment before rclpy is loaded."""
from quad_core.environment import node_entry

reference = node_entry("quad_trajectory.trajectory_node")
