<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_tools</name>
  <version>0.1.0</version>
  <description>
    The hybrid command line: root, stability-limit and accuracy analysis, root-locus figures,
    the paper's table, and (with the node packages) distributed runs and their analysis.
  </description>
  <maintainer email="maintainers@users.noreply.hybriddelay.example">Hybrid loop maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>compensators</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>hybrid_common</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
