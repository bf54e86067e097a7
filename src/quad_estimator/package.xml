<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_estimator</name>
  <version>0.1.0</version>
  <description>Error-state Kalman filter on the IMU and a delayed pose: the state the controllers fly on when the vehicle has sensors.</description>
  <maintainer email="dev@example.com">Quad control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>quad_core</exec_depend>
  <exec_depend>quad_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>quad_se3</test_depend>
  <test_depend>quad_trajectory</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
