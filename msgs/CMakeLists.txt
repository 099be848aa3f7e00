cmake_minimum_required(VERSION 3.16)
project(bi3d_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(shape_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CameraView.msg"
  "msg/SceneObject.msg"
  "msg/Observation.msg"
  "msg/BimanualKeypose.msg"
  "msg/PlanStatus.msg"
  "msg/PolicyStatus.msg"
  "msg/EpisodeStatus.msg"
  "srv/ResetEpisode.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs shape_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
