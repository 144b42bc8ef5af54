cmake_minimum_required(VERSION 3.18)
project(rimp_arm LANGUAGES C)

# Compile the servo-valve plugin against the headers of the exact MuJoCo wheel
# that the build environment holds (pinned in pyproject.toml).
find_package(Python 3.11 REQUIRED COMPONENTS Interpreter)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import mujoco, os, glob; d = os.path.dirname(mujoco.__file__); print(mujoco.__version__); print(os.path.join(d, 'include')); print(sorted(glob.glob(os.path.join(d, 'libmujoco.so*')))[0])"
  OUTPUT_VARIABLE _mj OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _mj_rc)
if(NOT _mj_rc EQUAL 0)
  message(FATAL_ERROR "mujoco is not importable in the build environment")
endif()
string(REPLACE "\n" ";" _mj "${_mj}")
list(GET _mj 0 MUJOCO_VERSION)
list(GET _mj 1 MUJOCO_INCLUDE_DIR)
list(GET _mj 2 MUJOCO_LIBRARY)
message(STATUS "MuJoCo ${MUJOCO_VERSION}: ${MUJOCO_INCLUDE_DIR}, ${MUJOCO_LIBRARY}")

add_subdirectory(models/plugins/servo_valve)

configure_file(rimp_arm/_build_info.py.in "${CMAKE_CURRENT_BINARY_DIR}/_build_info.py" @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/_build_info.py" DESTINATION rimp_arm)
