<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rehab_study</name>
  <version>0.1.0</version>
  <description>Virtual clinical studies: many virtual subjects of a protocol through the in-process loop on Dask distributed, with population distributions, effect sizes, the protocol's verdicts on the population and an HTML study report. Not needed on a robot PC.</description>
  <maintainer email="maintainers@rehab-ros.org">rehab-ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rehab_bringup</exec_depend>
  <exec_depend>rehab_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
