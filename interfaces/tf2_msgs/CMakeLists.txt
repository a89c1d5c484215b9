cmake_minimum_required(VERSION 3.20)
project(tf2_msgs NONE)
enable_language(C CXX)

# Only tf2_msgs/msg/TFMessage, defined as upstream (same type hash), for environments
# without tf2_msgs: flapping_sil's setup.py builds it next to the ROS 2 wheels, which have
# no tf2_msgs. See flapping_sil's docs/messages.md.
option(TF2_MSGS_REFUSE_IF_INSTALLED
  "Fail where a full tf2_msgs (with TF2Error) is already installed: this one would shadow it" ON)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

if(TF2_MSGS_REFUSE_IF_INSTALLED)
  # An overlay with this package would hide the installed one's other interfaces
  # (TF2Error, the services and action tf2_ros uses).
  string(REPLACE ":" ";" _tf2_msgs_prefixes "$ENV{AMENT_PREFIX_PATH}:$ENV{CMAKE_PREFIX_PATH}")
  list(APPEND _tf2_msgs_prefixes ${CMAKE_PREFIX_PATH})
  foreach(_prefix IN LISTS _tf2_msgs_prefixes)
    if(_prefix AND EXISTS "${_prefix}/share/tf2_msgs/msg/TF2Error.msg")
      message(FATAL_ERROR "tf2_msgs is already installed in ${_prefix}: use that one and leave "
        "this stand-in out of the build (it has TFMessage only and would shadow the rest)")
    endif()
  endforeach()
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# Mends the ROS 2 wheels' exported include directories; not needed (and not there) when
# this folder is built on its own on a normal ROS 2 install.
include("${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/wheel_python_includes.cmake" OPTIONAL)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
