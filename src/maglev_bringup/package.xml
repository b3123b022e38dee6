<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_bringup</name>
  <version>0.1.0</version>
  <description>Launch file, parameter file, Fast DDS profile and scenarios of the maglev stack.</description>
  <maintainer email="maglev@example.com">maglev team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_description</exec_depend>
  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>maglev_control</exec_depend>
  <exec_depend>maglev_driver</exec_depend>
  <exec_depend>maglev_ros</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
