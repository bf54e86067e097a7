<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_mpc</name>
  <version>0.1.0</version>
  <description>Attitude loop: linear-parameter-varying model predictive control solved with OSQP, producing torques U2-U4.</description>
  <maintainer email="dev@example.com">Quad control team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>quad_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
