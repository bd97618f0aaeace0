<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>blindgrasp_sim</name>
  <version>0.1.0</version>
  <description>pybullet simulation of the right Allegro Hand V4 holding an object, on the same topics as the hardware driver: primitive hand model, scenarios, grasp formation, lockstep and paced modes.</description>
  <maintainer email="blindgrasp@example.org">blindgrasp team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>blindgrasp_bringup</exec_depend>  <!-- node names, launch files -->
  <exec_depend>allegro_description</exec_depend>
  <exec_depend>blindgrasp_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pybullet is a pip dependency (requirements/stack.txt); no rosdep key on every distro. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
