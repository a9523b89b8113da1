cmake_minimum_required(VERSION 3.16)
project(nbvs_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SignalBlock.msg"
  "msg/Waveform.msg"
  "msg/TrajectorySpec.msg"
  "msg/IterationReport.msg"
  "msg/ComplianceSpectrum.msg"
  "msg/PronySeries.msg"
  "msg/RigParameters.msg"
  "msg/ForceCurve.msg"
  "msg/CantileverCalibration.msg"
  "srv/GenerateTrajectory.srv"
  "srv/GetTrajectory.srv"
  "srv/SelectSurface.srv"
  "srv/EstimateCompliance.srv"
  "srv/AcquireSignal.srv"
  "srv/MoveStage.srv"
  "action/ExecuteWaveform.action"
  "action/LearnTrajectory.action"
  "action/MeasureCompliance.action"
  "action/Approach.action"
  "action/CalibrateSensitivity.action"
  "action/ThermalTune.action"
  "action/Withdraw.action"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
