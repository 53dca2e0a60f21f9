cmake_minimum_required(VERSION 3.16)
project(jaw_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/StrainGaugeForce.msg"
  "msg/LowerBarPosition.msg"
  "msg/DeviceResistance.msg"
  "msg/JawState.msg"
  "msg/TrialCondition.msg"
  "msg/TrialEvent.msg"
  "msg/ResistanceBlock.msg"
  "msg/BarStateBlock.msg"
  "msg/RigRun.msg"
  "msg/SensorBlock.msg"
  "srv/ArmSolenoid.srv"
  "srv/ReleaseSolenoid.srv"
  "srv/StartTrial.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
