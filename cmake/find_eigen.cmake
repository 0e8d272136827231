# Finds Eigen 3.4 (header-only, used inside the library only). A system Eigen is preferred;
# where there is none (macOS without Homebrew's, a non-root user, a CI image without apt) the
# PyPI package cmeel-eigen, a build requirement of the Python package, supplies one under
# <site-packages>/cmeel.prefix. The build's Python is asked where that is, so this works in
# pip's isolated build environment as well as in a venv with cmeel-eigen installed.
#
#   GYROCAL_EIGEN_FROM = auto   (default) system first, then cmeel-eigen
#                        system only a system (or CMAKE_PREFIX_PATH) Eigen
#                        cmeel  only cmeel-eigen's: how the fallback is tested on a machine
#                               that has a system Eigen
set(GYROCAL_EIGEN_FROM "auto" CACHE STRING "Where Eigen3 comes from: auto, system or cmeel")
set_property(CACHE GYROCAL_EIGEN_FROM PROPERTY STRINGS auto system cmeel)
if(NOT GYROCAL_EIGEN_FROM MATCHES "^(auto|system|cmeel)$")
  message(FATAL_ERROR "GYROCAL_EIGEN_FROM must be auto, system or cmeel, got '${GYROCAL_EIGEN_FROM}'")
endif()

if(GYROCAL_EIGEN_FROM STREQUAL "system")
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
elseif(GYROCAL_EIGEN_FROM STREQUAL "auto")
  find_package(Eigen3 3.4 QUIET NO_MODULE)
endif()

if(NOT Eigen3_FOUND)
  # scikit-build-core sets Python_EXECUTABLE to the interpreter running the build; a plain
  # cmake run looks one up (its own namespace, so the bindings' find_package(Python) is not
  # affected).
  set(_gyrocal_python "${Python_EXECUTABLE}")
  if(NOT _gyrocal_python)
    find_package(Python3 COMPONENTS Interpreter QUIET)
    set(_gyrocal_python "${Python3_EXECUTABLE}")
  endif()
  set(_gyrocal_cmeel_prefix "")
  if(_gyrocal_python)
    # Every sys.path entry, not only site.getsitepackages(): pip's build environment adds its
    # overlay directories to sys.path, not to the site-packages list.
    execute_process(
      COMMAND "${_gyrocal_python}" -c
        "import os, sys; print(next((os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isfile(os.path.join(p, 'cmeel.prefix', 'share', 'eigen3', 'cmake', 'Eigen3Config.cmake'))), ''))"
      OUTPUT_VARIABLE _gyrocal_cmeel_prefix
      OUTPUT_STRIP_TRAILING_WHITESPACE
      RESULT_VARIABLE _gyrocal_rc)
    if(NOT _gyrocal_rc EQUAL 0)
      set(_gyrocal_cmeel_prefix "")
    endif()
  endif()
  if(NOT _gyrocal_cmeel_prefix)
    message(FATAL_ERROR
      "Eigen 3.4 not found (GYROCAL_EIGEN_FROM=${GYROCAL_EIGEN_FROM}). Install a system Eigen "
      "(e.g. apt-get install libeigen3-dev, brew install eigen) or the Python package "
      "cmeel-eigen (pip install cmeel-eigen) for the Python interpreter "
      "'${_gyrocal_python}'; `pip install .` does the latter by itself.")
  endif()
  # A cached Eigen3_DIR (say the system's, from an earlier configure of this build tree in
  # auto mode) would win over PATHS; forget it so the cmeel copy is the one found.
  unset(Eigen3_DIR CACHE)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE PATHS "${_gyrocal_cmeel_prefix}" NO_DEFAULT_PATH)
  message(STATUS "Eigen ${Eigen3_VERSION} from cmeel-eigen: ${_gyrocal_cmeel_prefix}")
else()
  message(STATUS "Eigen ${Eigen3_VERSION}: ${Eigen3_DIR}")
endif()
