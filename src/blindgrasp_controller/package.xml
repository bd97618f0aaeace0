<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>blindgrasp_controller</name>
  <version>0.1.0</version>
  <description>The robust tactile-based blind-grasping manipulation law of Shaw-Cortez et al. and the conventional virtual-frame PD baseline (Tahara et al. 2010) as a pure NumPy library and a 333 Hz ROS 2 node for the Allegro Hand V4.</description>
  <maintainer email="blindgrasp@example.org">blindgrasp team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>blindgrasp_bringup</exec_depend>  <!-- node names, launch files -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>blindgrasp_msgs</exec_depend>
  <exec_depend>allegro_description</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>  <!-- optional: compiled.py falls back to NumPy -->
  <exec_depend>python3-yaml</exec_depend>  <!-- postures.py reads the posture table -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
