cmake_minimum_required(VERSION 3.22)
project(swarm_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(service_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# Workaround for the ROS 2 Jazzy Python wheels (no-op on a normal ROS install): the exported
# `*__rosidl_generator_py` targets of the message wheels name the include directories of the
# machine the wheels were built on (/opt/python/...), and CMake refuses imported targets whose
# include directories do not exist. Point them at this interpreter's Python and NumPy headers.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_swarm_msgs_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _swarm_msgs_imported)
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _includes)
    continue()
  endif()
  set(_fixed "")
  foreach(_dir IN LISTS _includes)
    if(NOT EXISTS "${_dir}" AND _dir MATCHES "numpy")
      list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
    elseif(NOT EXISTS "${_dir}" AND _dir MATCHES "include/python3")
      list(APPEND _fixed ${Python3_INCLUDE_DIRS})
    else()
      list(APPEND _fixed "${_dir}")
    endif()
  endforeach()
  if(NOT "${_fixed}" STREQUAL "${_includes}")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SwarmState.msg"
  "msg/World.msg"
  "msg/MotorCommand.msg"
  "msg/SwarmEvent.msg"
  "msg/SwarmMetrics.msg"
  "msg/NodeReady.msg"
  "srv/ResetEpisode.srv"
  "srv/Takeoff.srv"
  "srv/Land.srv"
  "srv/GoTo.srv"
  "srv/AddObstacle.srv"
  "srv/RemoveObstacle.srv"
  "action/FlyTo.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
