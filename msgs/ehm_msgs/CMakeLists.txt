cmake_minimum_required(VERSION 3.16)
project(ehm_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# The ros-jazzy-* PyPI wheels export CMake targets whose INTERFACE_INCLUDE_DIRECTORIES name the include
# directory of the machine they were built on (/opt/python/cp311-cp311/include/python3.11). CMake refuses
# imported targets with non-existent include paths at generate time, so drop such entries here
# (see ROS_WHEELS.md). Applied to every imported target visible after the find_package calls.
function(ehm_prune_missing_includes)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc)
      set(_kept "")
      foreach(_d IN LISTS _inc)
        if(_d MATCHES "^\\$<" OR EXISTS "${_d}")
          list(APPEND _kept "${_d}")
        endif()
      endforeach()
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CylinderTrajectory.msg"
  "msg/ValveCommand.msg"
  "msg/HydraulicState.msg"
  "msg/ControllerState.msg"
  "msg/CylinderStateBatch.msg"
  "msg/JointTolerance.msg"
  "action/FollowJointTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs trajectory_msgs action_msgs
)

ehm_prune_missing_includes()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
