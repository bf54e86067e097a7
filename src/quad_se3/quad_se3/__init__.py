"""quad_se3. The node executables start through quad_core.environment.node_entry, which
checks the environment before rclpy is loaded."""
from quad_core.environment import node_entry

position = node_entry("quad_se3.position_node")
attitude = node_entry("quad_se3.attitude_node")
