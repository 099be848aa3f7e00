<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bi3d</name>
  <version>0.1.0</version>
  <description>ROS-free core of the bi3d stack: simulator, planner, policies, bag datasets, evaluation. Depends on no ROS package.</description>
  <maintainer email="bi3d@example.org">bi3d developers</maintainer>
  <license>Apache-2.0</license>

  <!-- pybullet, ompl, rosbags and torch have no rosdep keys: pip installs them
       (requirements.txt). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
