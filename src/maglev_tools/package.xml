<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>maglev_tools</name>
  <version>0.1.0</version>
  <description>The maglev command: process management, introspection, bags, plots, the demo.</description>
  <maintainer email="maglev@example.com">maglev team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>maglev_description</exec_depend>
  <exec_depend>maglev_sim</exec_depend>
  <exec_depend>maglev_experiments</exec_depend>
  <exec_depend>maglev_control</exec_depend>
  <exec_depend>maglev_driver</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>maglev_ros</exec_depend>
  <exec_depend>maglev_bringup</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
