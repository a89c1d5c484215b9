cmake_minimum_required(VERSION 3.20)
project(flapping_sil NONE)
# C for the generated message support code, C++ for the C++ type support.
enable_language(C CXX)

# One CMakeLists.txt for both builds:
# - colcon on a normal ROS 2 install (build type ament_cmake): interfaces + the Python
#   package + config/, all into the install space;
# - `pip install` (setup.py's build_ext runs this file into a temporary prefix with
#   FLAPPING_SIL_INSTALL_PYTHON_PACKAGE=OFF; setuptools installs the Python package, the
#   config and the scripts itself). See docs/messages.md.
option(FLAPPING_SIL_INSTALL_PYTHON_PACKAGE
  "Install the hand-written Python package and config/ (OFF when driven by setup.py)" ON)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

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

set(msg_files
  "msg/ActuatorCommand.msg"
  "msg/AutopilotStatus.msg"
  "msg/PilotSetpoint.msg"
)
rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs
)

if(FLAPPING_SIL_INSTALL_PYTHON_PACKAGE)
  # The generator above installed the Python package `flapping_sil` (an empty __init__.py,
  # the msg/ subpackage, the flapping_sil_s__rosidl_typesupport_*.so modules, an egg-info).
  # Our hand-written package has the same name: install it into the same folder, after the
  # generator's files, so our __init__.py replaces the empty one and the generated files
  # stay beside our modules (`import flapping_sil.engine` and
  # `from flapping_sil.msg import ActuatorCommand` both work).
  # Not ament_python_install_package(flapping_sil): for a name the generator already used it
  # fails (duplicate targets ament_cmake_python_*_flapping_sil, ros2/rosidl_python#141).
  # The excluded names are what an editable pip install (make test) generates into the
  # source tree (git-ignored); stale, they must not replace the freshly generated files.
  # ("msg/*" is the form `colcon build --symlink-install` matches.)
  install(DIRECTORY ${PROJECT_NAME}/
    DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}"
    PATTERN "__pycache__" EXCLUDE
    PATTERN "*.pyc" EXCLUDE
    PATTERN "*.nbi" EXCLUDE
    PATTERN "*.nbc" EXCLUDE
    PATTERN "msg" EXCLUDE
    PATTERN "msg/*" EXCLUDE
    PATTERN "${PROJECT_NAME}_s__rosidl_typesupport_*" EXCLUDE
  )

  # Every console script of pyproject.toml ([project.scripts]) as an executable in
  # lib/flapping_sil/, where `ros2 run flapping_sil <name>` looks; the "flapping-sil-"
  # prefix the scripts carry on PATH is dropped there (flapping-sil-plant -> plant).
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
    "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml")
  set(_flapping_sil_scripts_dir "${CMAKE_CURRENT_BINARY_DIR}/console_scripts")
  file(REMOVE_RECURSE "${_flapping_sil_scripts_dir}")
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c "
import sys
from pathlib import Path
try:
    import tomllib
except ImportError:
    try:
        import tomli as tomllib
    except ImportError:
        sys.exit('neither tomllib (Python >= 3.11) nor tomli is available')
scripts = tomllib.loads(Path(sys.argv[1]).read_text())['project'].get('scripts', {})
out = Path(sys.argv[2])
out.mkdir(parents=True)
for name, target in sorted(scripts.items()):
    module, _, func = target.partition(':')
    (out / name.removeprefix('flapping-sil-')).write_text(
        '#!' + sys.argv[3] + '\\n'
        f'# {name} = {target} (pyproject.toml [project.scripts]); generated by CMakeLists.txt\\n'
        'import sys\\n'
        f'from {module} import {func.split(\".\")[0]}\\n'
        f'sys.exit({func}())\\n')
"
      "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" "${_flapping_sil_scripts_dir}"
      "${Python3_EXECUTABLE}"
    RESULT_VARIABLE _flapping_sil_scripts_result
    ERROR_VARIABLE _flapping_sil_scripts_error)
  if(_flapping_sil_scripts_result EQUAL 0)
    file(GLOB _flapping_sil_scripts "${_flapping_sil_scripts_dir}/*")
    install(PROGRAMS ${_flapping_sil_scripts} DESTINATION lib/${PROJECT_NAME})
  else()
    message(WARNING "console scripts not installed to lib/${PROJECT_NAME}: "
      "${_flapping_sil_scripts_error}")
  endif()

  install(DIRECTORY config/ DESTINATION share/${PROJECT_NAME}/config)
  # the reference bags `flapping-sil score` compares a controller against (next to config/)
  install(DIRECTORY bags/ DESTINATION share/${PROJECT_NAME}/bags)
  # Scenarios name their parameter files relative to config/ (flapping_sil.paths), which
  # the installed package cannot find from its Python prefix alone: sourcing the workspace
  # points FLAPPING_SIL_CONFIG at share/flapping_sil/config, unless it is already set.
  set(_flapping_sil_hook "${CMAKE_CURRENT_BINARY_DIR}/flapping_sil_config.sh")
  file(WRITE "${_flapping_sil_hook}"
    ": \"\${FLAPPING_SIL_CONFIG:=\$AMENT_CURRENT_PREFIX/share/${PROJECT_NAME}/config}\"\n"
    "export FLAPPING_SIL_CONFIG\n")
  set(AMENT_CMAKE_ENVIRONMENT_HOOKS_DESC_flapping_sil_config
    "set-if-unset;FLAPPING_SIL_CONFIG;share/${PROJECT_NAME}/config")
  ament_environment_hooks("${_flapping_sil_hook}")
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/launch")
    install(DIRECTORY launch/ DESTINATION share/${PROJECT_NAME}/launch)
  endif()
endif()

if(BUILD_TESTING AND FLAPPING_SIL_INSTALL_PYTHON_PACKAGE)
  find_package(ament_cmake_pytest QUIET)
  if(ament_cmake_pytest_FOUND)
    ament_add_pytest_test(flapping_sil_pytest test TIMEOUT 1800)
  endif()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
