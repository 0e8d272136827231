cmake_minimum_required(VERSION 3.18)

# The version lives in the public header; read it from there so the two never disagree.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/include/gyrocal/gyrocal.h" _gyrocal_version_lines
     REGEX "^#define GYROCAL_VERSION_(MAJOR|MINOR|PATCH) [0-9]+$")
foreach(_line IN LISTS _gyrocal_version_lines)
  string(REGEX REPLACE "^#define GYROCAL_VERSION_([A-Z]+) ([0-9]+)$" "\\1;\\2" _pair "${_line}")
  list(GET _pair 0 _key)
  list(GET _pair 1 _value)
  set(_gyrocal_${_key} ${_value})
endforeach()

project(gyrocal
  VERSION ${_gyrocal_MAJOR}.${_gyrocal_MINOR}.${_gyrocal_PATCH}
  DESCRIPTION "Gyro installation-error calibration by gyro-axis dither"
  LANGUAGES C CXX)

option(GYROCAL_BUILD_TESTS "Build the C tests (ctest)" ${PROJECT_IS_TOP_LEVEL})
option(GYROCAL_BUILD_BENCH "Build the C benchmarks" OFF)
option(GYROCAL_BUILD_PYTHON "Build the Python extension module (used by pip install .)" OFF)
option(GYROCAL_INSTALL "Install the C library, header and CMake/pkg-config files" ${PROJECT_IS_TOP_LEVEL})
set(GYROCAL_SANITIZE "" CACHE STRING "Sanitizers for the library and tests, e.g. address,undefined or thread")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

include(cmake/find_eigen.cmake)
find_package(Threads REQUIRED)
include(GNUInstallDirs)

set(GYROCAL_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
if(GYROCAL_SANITIZE)
  set(_gyrocal_sanitizers "${GYROCAL_SANITIZE}")
  # GCC's "undefined" leaves out float-cast-overflow (a double beyond the integer range
  # converted to it), which clang's includes. GCC at -O2 still misses a conversion it folds
  # with floor (sea_solver.cpp's acquisition grid, found by the clang fuzz build, was one).
  if(_gyrocal_sanitizers MATCHES "undefined" AND NOT _gyrocal_sanitizers MATCHES "float-cast-overflow")
    string(APPEND _gyrocal_sanitizers ",float-cast-overflow")
  endif()
  add_compile_options(-fsanitize=${_gyrocal_sanitizers} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${_gyrocal_sanitizers})
endif()

# One set of objects, built position-independent, feeds both the shared and the static library.
file(GLOB GYROCAL_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src/*.cpp")
add_library(gyrocal_objects OBJECT ${GYROCAL_SOURCES})
set_target_properties(gyrocal_objects PROPERTIES
  POSITION_INDEPENDENT_CODE ON
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(gyrocal_objects
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src)
target_compile_definitions(gyrocal_objects PRIVATE GYROCAL_BUILDING)
target_compile_options(gyrocal_objects PRIVATE ${GYROCAL_WARNINGS})
target_link_libraries(gyrocal_objects PRIVATE $<BUILD_INTERFACE:Eigen3::Eigen>)
# The lock-in loop may fuse multiply-adds where the CPU has FMA (its AVX2 path); results then
# differ from the baseline path in the last bits only.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src/lockin.cpp
  PROPERTIES COMPILE_OPTIONS "-ffp-contract=fast")
# The compensator promises bitwise identical results on every path (scalar, SSE2, AVX2,
# AVX-512, streaming or not), and so do the ls push's lane sums (block_lanes.cpp) and the
# fused time check (spike_rows_avx2.cpp, t_first + m dt as the scalar check rounds it): no
# multiply-add may be fused, whatever target or -march.
set_source_files_properties(
  ${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src/block_lanes.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src/spike_rows_avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src/compensator.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/src/compensator_kernels.cpp
  PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")

add_library(gyrocal SHARED $<TARGET_OBJECTS:gyrocal_objects>)
add_library(gyrocal_static STATIC $<TARGET_OBJECTS:gyrocal_objects>)
foreach(_target gyrocal gyrocal_static)
  target_include_directories(${_target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${_target} PRIVATE Threads::Threads)
endforeach()
target_compile_definitions(gyrocal_static INTERFACE GYROCAL_STATIC_DEFINE)
# A C program linking the static library needs the C++ runtime and libm, which a C link
# line does not bring by itself.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang" AND NOT APPLE)
  target_link_libraries(gyrocal_static INTERFACE stdc++ m)
endif()
set_target_properties(gyrocal PROPERTIES
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
set_target_properties(gyrocal_static PROPERTIES OUTPUT_NAME gyrocal_static)
add_library(gyrocal::gyrocal ALIAS gyrocal)
add_library(gyrocal::gyrocal_static ALIAS gyrocal_static)

if(GYROCAL_INSTALL)
  include(cmake/install.cmake)
endif()

if(GYROCAL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/c)
  add_subdirectory(examples)
endif()

if(GYROCAL_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(GYROCAL_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

option(GYROCAL_BUILD_FUZZ "Build the libFuzzer harnesses in tests/fuzz (clang only)" OFF)
if(GYROCAL_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
