# rosdep keys for the Python libraries the stack uses that rosdep's own database lacks.
# Register once on a ROS machine (see README, "On a ROS 2 install"):
#   echo "yaml file://$PWD/src/quad_bringup/rosdep/quad.yaml" \
#     | sudo tee /etc/ros/rosdep/sources.list.d/50-quad.list && rosdep update
# The versions the stack is tested with are the pins of requirements.lock.
python3-osqp-pip:
  debian:
    pip:
      packages: [osqp]
  ubuntu:
    pip:
      packages: [osqp]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
# distributed: the engine of compare and tune (quad_ga_tuner.engine); bokeh: its dashboard
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed, bokeh]
  ubuntu:
    pip:
      packages: [distributed, bokeh]
