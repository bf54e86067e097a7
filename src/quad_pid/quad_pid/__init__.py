"""quad_pid. The node executables start through quad_core.environment.node_entry, which
checks the environment before rclpy is loaded."""
from quad_core.environment import node_entry

position = node_entry("quad_pid.position_node")
attitude = node_entry("quad_pid.attitude_node")
