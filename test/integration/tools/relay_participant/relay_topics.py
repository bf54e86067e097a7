"""The relay's declaration as a lockstep participant (ROS-free): what the entry point
``relay = relay_topics:TOPICS`` of the group quad_core.participants names (see
``quad_relay_participant-0.1.0.dist-info/entry_points.txt`` beside this file). With this
folder on PYTHONPATH, every process of the graph reads it into quad_core.contract.TOPICS;
the node that publishes the topic is ``tools/relay.py``."""
from quad_core.contract import WORLD_FRAME, Topic

RELAY_NODE = "relay"

TOPICS = (
    Topic("reference_relayed", "trajectory_msgs/msg/MultiDOFJointTrajectory", RELAY_NODE,
          WORLD_FRAME, stepped=True,
          doc="each step's reference, as the relay received it (the same bytes and stamp)"),
)
