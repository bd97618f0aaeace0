cmake_minimum_required(VERSION 3.8)
project(blindgrasp_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ControllerState.msg"
  "msg/ObjectState.msg"
  "msg/FingertipContact.msg"
  "msg/ContactState.msg"
  "msg/TactileContact.msg"
  "msg/TactileContacts.msg"
  "srv/SetReference.srv"
  "srv/SetControllerMode.srv"
  "srv/ResetScenario.srv"
  "srv/ApplyWrench.srv"
  "srv/StepSimulation.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

# ament_lint_auto is not on the package index (see README); the interfaces are tested from
# the workspace's pytest suite instead.
ament_export_dependencies(rosidl_default_runtime)
ament_package()
