cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# tf2_msgs as an interface package built against the ros-jazzy-* PyPI wheels (which have no tf2_msgs):
# TFMessage for /tf and /tf_static, TF2Error. Self-contained, so it can be copied into any workspace.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

# The wheels' exported CMake targets name an include directory of the machine they were built on
# (/opt/python/cp311-cp311/include/python3.11); CMake refuses imported targets with non-existent include
# paths at generate time, so drop such entries (the same work-around as msgs/ehm_msgs).
function(tf2_msgs_prune_missing_includes)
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
  "msg/TFMessage.msg"
  "msg/TF2Error.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

tf2_msgs_prune_missing_includes()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
