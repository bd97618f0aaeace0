<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>blindgrasp_trials</name>
  <version>0.1.0</version>
  <description>Closed-loop manipulation trials of the blindgrasp stack: run the simulator and the controller, record a rosbag2 (MCAP) bag, compute metrics, plot, run named suites, report on recorded bags.</description>
  <maintainer email="blindgrasp@example.org">blindgrasp team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>blindgrasp_bringup</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>blindgrasp_msgs</exec_depend>
  <exec_depend>allegro_description</exec_depend>
  <exec_depend>blindgrasp_controller</exec_depend>
  <exec_depend>blindgrasp_sim</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags is not packaged in rosdep; it comes from requirements/stack.txt (pip). -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
