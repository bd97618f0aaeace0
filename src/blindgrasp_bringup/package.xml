<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>blindgrasp_bringup</name>
  <version>0.1.0</version>
  <description>The node graph of the blindgrasp stack as data (node names, executables, parameter files, launch arguments), the launch files built from it, and the lab-PC bring-up.</description>
  <maintainer email="blindgrasp@example.org">blindgrasp team</maintainer>
  <license>Apache-2.0</license>

  <!-- The node packages exec_depend on this one (they take their node names from its table), so it
       cannot declare them back without a cycle: its launch files find their executables at run time. -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>  <!-- markers.py -->
  <exec_depend>sensor_msgs</exec_depend>  <!-- topic_hand.py -->
  <exec_depend>allegro_description</exec_depend>  <!-- topic_hand.py: the joint table, the hand interface -->
  <!-- display_launch.py / rviz:=true: on a lab PC from apt -->
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
