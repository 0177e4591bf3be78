cmake_minimum_required(VERSION 3.8)
project(truss_assembly_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
# ExecuteAssembly.action: goal ids and status types (rosidl would add it implicitly)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Sve.msg"
  "msg/Truss.msg"
  "msg/AssemblyTask.msg"
  "msg/MissionSequence.msg"
  "msg/Impulse.msg"
  "msg/KeepOut.msg"
  "msg/Capsule.msg"
  "msg/Trajectory.msg"
  "msg/RobotState.msg"
  "msg/AssemblyStatus.msg"
  "msg/Burn.msg"
  "msg/OffPlan.msg"
  "srv/PlanTrajectory.srv"
  "srv/ReplanSequence.srv"
  "srv/CommandRobot.srv"
  "action/ExecuteAssembly.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
