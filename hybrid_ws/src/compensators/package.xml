<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>compensators</name>
  <version>0.1.0</version>
  <description>
    ROS-free numeric core of the hybrid-loop workspace: plant documents, delay-compensator
    design, the exact discrete closed-loop model of any linear plant, the reference sampled
    simulation, root-locus sweeps, the stability guard's judgement and the design atlas.
  </description>
  <maintainer email="maintainers@users.noreply.hybriddelay.example">Hybrid loop maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
