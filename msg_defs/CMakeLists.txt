cmake_minimum_required(VERSION 3.16)
project(hems_vibration_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SignalBlock.msg"
  "msg/CabinLayout.msg"
  "msg/SubjectRating.msg"
  "msg/VibrationIndex.msg"
  "msg/LayoutScore.msg"
  "msg/LayoutRanking.msg"
  "msg/PlotPoints.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
