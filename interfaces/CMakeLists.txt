cmake_minimum_required(VERSION 3.8)
project(curved_deposition_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/DepositionSummary.msg
  msg/ExecutionStatus.msg
  srv/PlanDeposition.srv
  action/PlanDeposition.action
  DEPENDENCIES geometry_msgs nav_msgs sensor_msgs trajectory_msgs
)

# ROS 2 from PyPI wheels: the exported *__rosidl_generator_py targets of the message packages list
# the wheel build image's Python include folders (/opt/python/...), which do not exist here.
# Replace every missing include folder of those targets by this build's Python and NumPy headers.
# On a regular Jazzy install all folders exist and nothing changes.
get_directory_property(imported_targets IMPORTED_TARGETS)
foreach(target ${imported_targets})
  if(target MATCHES "__rosidl_generator_py$")
    get_target_property(include_dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(include_dirs)
      set(fixed_dirs "")
      set(replaced FALSE)
      foreach(dir ${include_dirs})
        if(EXISTS "${dir}" OR dir MATCHES "^\\$<")
          list(APPEND fixed_dirs "${dir}")
        else()
          set(replaced TRUE)
        endif()
      endforeach()
      if(replaced)
        list(APPEND fixed_dirs ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
        list(REMOVE_DUPLICATES fixed_dirs)
        set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${fixed_dirs}")
      endif()
    endif()
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
