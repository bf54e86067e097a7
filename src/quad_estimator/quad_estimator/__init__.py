"""quad_estimator. The node executable starts through quad_core.environment.node_entry,
which checks the environment before rclpy is loaded."""
from quad_core.environment import node_entry

estimator = node_entry("quad_estimator.estimator_node")
