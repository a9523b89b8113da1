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

# scripts/bootstrap.py builds these interfaces for rclpy alone, where nothing loads the
# C++-only type supports: with NBVS_MSGS_UNOPTIMISED_CPP they are still built and installed
# but without optimisation, which shortens that build (docs/testing.md).  Off by default: a
# colcon build on a ROS PC gets every type support at the build type's optimisation.
option(NBVS_MSGS_UNOPTIMISED_CPP "compile the C++-only type supports at -O0" OFF)
if(NBVS_MSGS_UNOPTIMISED_CPP)
  foreach(_ts rosidl_typesupport_cpp rosidl_typesupport_fastrtps_cpp
          rosidl_typesupport_introspection_cpp)
    if(TARGET ${PROJECT_NAME}__${_ts})
      target_compile_options(${PROJECT_NAME}__${_ts} PRIVATE -O0)
    endif()
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
