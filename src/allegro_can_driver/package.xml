<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>allegro_can_driver</name>
  <version>0.1.0</version>
  <description>Allegro Hand V4 over SocketCAN with python-can: pure V4 codec, hand session (start-up, 333 Hz streaming, torque, watchdog, reconnect, second-sender refusal), a CAN-level hand emulator and a lifecycle driver node.</description>
  <maintainer email="blindgrasp@example.org">blindgrasp team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>allegro_description</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>blindgrasp_bringup</exec_depend>  <!-- node names, launch files -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
