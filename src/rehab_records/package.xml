<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rehab_records</name>
  <version>0.1.0</version>
  <description>Patient records across sessions: a pseudonymous store (SQLite or PostgreSQL), progress reports, adaptation state carried over, FHIR R4 and CSV export.</description>
  <maintainer email="maintainers@rehab-ros.org">rehab-ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rehab_sim</exec_depend>
  <exec_depend>rehab_control</exec_depend>
  <exec_depend>python3-sqlalchemy</exec_depend>
  <exec_depend>python3-psycopg</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- fhir.resources (FHIR R4 models) has no rosdep key: pip install fhir.resources==6.4.0 -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
