# Included after the find_package() calls of the message packages an interface package
# depends on (CMakeLists.txt, interfaces/tf2_msgs/CMakeLists.txt).
#
# The ROS 2 message wheels on PyPI export *__rosidl_generator_py targets whose include
# directories are the wheel builder's Python (/opt/python/cp311-cp311/...). Where such a
# directory does not exist, use this interpreter's Python and NumPy headers instead. On a
# normal ROS 2 install every directory exists and nothing changes.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
  OUTPUT_VARIABLE _flapping_sil_numpy_include
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _flapping_sil_numpy_result)
get_property(_flapping_sil_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _flapping_sil_imported)
  if(NOT _target MATCHES "__rosidl_generator_py$")
    continue()
  endif()
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_kept "")
  set(_missing FALSE)
  foreach(_dir IN LISTS _dirs)
    if(EXISTS "${_dir}" OR _dir MATCHES "^\\$<")
      list(APPEND _kept "${_dir}")
    else()
      set(_missing TRUE)
    endif()
  endforeach()
  if(_missing)
    if(NOT _flapping_sil_numpy_result EQUAL 0)
      message(FATAL_ERROR "${_target} needs the NumPy headers, but NumPy is not importable "
        "by ${Python3_EXECUTABLE}")
    endif()
    list(APPEND _kept ${Python3_INCLUDE_DIRS} "${_flapping_sil_numpy_include}")
    list(REMOVE_DUPLICATES _kept)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endif()
endforeach()
