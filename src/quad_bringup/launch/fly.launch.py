"""ros2 launch quad_bringup fly.launch.py [config:=tuned|paper] [mode:=lockstep|realtime]
[namespace:=/quad1] [gains:=FILE] [duration:=S] [estimator:=ekf] [compose:=true]

Starts the graph of ./quad fly (plant, reference, backstepping, mpc) with the same
parameters, on the plant's clock. It records nothing: `ros2 bag record -a -s mcap` beside it
does, or ./quad fly for the whole run folder. In lockstep the plant starts the flight once
both controllers are connected. compose:=true runs the same nodes in one process and one
executor (quad_bringup container), as ./quad fly --compose.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from quad_bringup.graph import LAUNCH_ARGUMENTS, launch_nodes


def _nodes(context, *args, **kwargs):
    values = {name: LaunchConfiguration(name).perform(context)
              for name, _, _ in LAUNCH_ARGUMENTS}
    return [Node(**spec) for spec in launch_nodes(**values)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=what)
         for name, default, what in LAUNCH_ARGUMENTS] + [OpaqueFunction(function=_nodes)])
