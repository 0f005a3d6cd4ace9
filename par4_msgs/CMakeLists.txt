cmake_minimum_required(VERSION 3.16)
project(par4_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
# Every package named in DEPENDENCIES needs its own find_package (and action_msgs for an action).
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TrackedObject.msg"
  "msg/TrackedObjectArray.msg"
  "msg/ConveyorState.msg"
  "msg/PickEvent.msg"
  "msg/TimedOutput.msg"
  "msg/OutputSwitch.msg"
  "msg/WorldOutcome.msg"
  "msg/ObjectTruth.msg"
  "srv/RequestPick.srv"
  "srv/PlanCycle.srv"
  "action/ExecuteTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
