<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>panto_sim</name>
  <version>0.1.0</version>
  <description>Finite-element catenary and lumped-mass pantograph plant, noisy sensors, offline runner, recorder and replay for panto.</description>
  <maintainer email="panto@example.org">panto developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>panto_msgs_py</exec_depend>
  <exec_depend>panto_estimator</exec_depend>
  <exec_depend>panto_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
