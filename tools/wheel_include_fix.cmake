# Injected with -DCMAKE_PROJECT_INCLUDE=<this file> when msg_defs is built against the
# ROS 2 Jazzy wheels from PyPI (make interfaces). Not used on a normal /opt/ros install.
#
# The wheels' exported CMake targets (e.g. geometry_msgs::geometry_msgs__rosidl_generator_py)
# list include directories of the machine that built them (/opt/python/cp311-cp311/...).
# CMake's generate step rejects imported targets whose INTERFACE_INCLUDE_DIRECTORIES name
# missing paths. At the end of configure, drop the missing plain paths from every imported
# target of the top-level directory. Generator expressions are kept as they are. No
# installed file is touched.
function(_truss_drop_missing_include_dirs)
  get_directory_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_type ${_t} TYPE)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "\\$<" OR EXISTS "${_d}")
        list(APPEND _kept "${_d}")
      else()
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      set_property(TARGET ${_t} PROPERTY INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _truss_drop_missing_include_dirs)
