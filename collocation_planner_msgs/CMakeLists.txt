cmake_minimum_required(VERSION 3.8)
project(collocation_planner_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PlanChecks.msg"
  "msg/Obstacle.msg"
  "msg/ObstacleArray.msg"
  "msg/PlanProgress.msg"
  "msg/ReplanEvent.msg"
  "msg/VehicleReport.msg"
  "msg/SimulatorReport.msg"
  "action/PlanPaths.action"
  DEPENDENCIES builtin_interfaces geometry_msgs nav_msgs std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
