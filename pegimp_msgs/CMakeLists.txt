cmake_minimum_required(VERSION 3.8)
project(pegimp_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ImpedanceParameters.msg"
  "msg/TrialCommand.msg"
  "msg/TrialResult.msg"
  "msg/CampaignStatus.msg"
  "msg/FriState.msg"
  "msg/RecorderStatus.msg"
  "srv/PredictSuccess.srv"
  "srv/SuggestImpedance.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
