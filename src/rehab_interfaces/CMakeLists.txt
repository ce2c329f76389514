cmake_minimum_required(VERSION 3.8)
project(rehab_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RobotState.msg"
  "msg/Target.msg"
  "msg/EffortCommand.msg"
  "msg/Disturbance.msg"
  "msg/Note.msg"
  "msg/NoteArray.msg"
  "msg/NoteResult.msg"
  "msg/SessionState.msg"
  "msg/ControllerStatus.msg"
  "msg/Metrics.msg"
  "msg/ObserverProgress.msg"
  "srv/SetMode.srv"
  "srv/StartSession.srv"
  "srv/SetPatient.srv"
  "srv/TeachPoint.srv"
  "srv/PathFile.srv"
  "srv/Summary.srv"
  "srv/Seek.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
