cmake_minimum_required(VERSION 3.21)
project(arm_msgs)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# ---------------------------------------------------------------------------
# Workaround for ROS 2 installed from the PyPI wheels (ros-* packages).
#
# The wheels' exported <pkg>__rosidl_generator_py targets carry the include
# paths of the machine that built them (/opt/python/cp311-cp311/...), and CMake
# rejects imported targets with non-existent include paths. Replace such paths
# by this interpreter's Python and NumPy include directories.
#
# On a regular ROS 2 installation no target has such paths, so this does
# nothing (and does not even look for Python here).
# ---------------------------------------------------------------------------
function(arm_msgs_fix_wheel_include_dirs)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  set(_broken)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_dir}")
        list(APPEND _broken ${_target})
        break()
      endif()
    endforeach()
  endforeach()
  if(NOT _broken)
    return()
  endif()

  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
  foreach(_target IN LISTS _broken)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    set(_fixed)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_dir}")
        list(APPEND _fixed ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      else()
        list(APPEND _fixed "${_dir}")
      endif()
    endforeach()
    list(REMOVE_DUPLICATES _fixed)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endforeach()
  list(LENGTH _broken _count)
  message(STATUS "arm_msgs: fixed the Python include paths of ${_count} imported wheel target(s)")
endfunction()

arm_msgs_fix_wheel_include_dirs()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ControllerState.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
