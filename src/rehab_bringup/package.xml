<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rehab_bringup</name>
  <version>0.1.0</version>
  <description>Configurations, protocols, launch files and the session runner.</description>
  <maintainer email="maintainers@rehab-ros.org">rehab-ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rehab_interfaces</exec_depend>
  <exec_depend>rehab_sim</exec_depend>
  <exec_depend>rehab_control</exec_depend>
  <exec_depend>rehab_metrics</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
