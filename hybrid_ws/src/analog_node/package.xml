<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>analog_node</name>
  <version>0.1.0</version>
  <description>
    The analog computer: integrates any linear plant of the run (the paper's pitch loop by
    default) exactly for the input it holds and publishes its state at a fine problem-time
    step; overload stops it cleanly.
  </description>
  <maintainer email="maintainers@users.noreply.hybriddelay.example">Hybrid loop maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>compensators</exec_depend>
  <exec_depend>hybrid_common</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
