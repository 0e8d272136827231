# libFuzzer harnesses (GYROCAL_BUILD_FUZZ=ON, clang only). Each harness links its own copy of
# the library built with coverage instrumentation and AddressSanitizer + UndefinedBehavior-
# Sanitizer, so the normal gyrocal / gyrocal_static targets stay untouched.
# Run them with scripts/fuzz.sh; docs/reliability.md explains the setup.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang" OR NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "GYROCAL_BUILD_FUZZ needs clang (libFuzzer): configure with "
                      "-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++")
endif()

set(GYROCAL_FUZZ_SANITIZERS address,undefined)
set(_fuzz_common -g -O1 -fno-omit-frame-pointer -fno-sanitize-recover=all
    -fsanitize=${GYROCAL_FUZZ_SANITIZERS})

add_library(gyrocal_fuzz_lib STATIC ${GYROCAL_SOURCES})
target_include_directories(gyrocal_fuzz_lib
  PUBLIC ${PROJECT_SOURCE_DIR}/libgyrocal/include
  PRIVATE ${PROJECT_SOURCE_DIR}/libgyrocal/src)
target_compile_definitions(gyrocal_fuzz_lib PUBLIC GYROCAL_STATIC_DEFINE PRIVATE GYROCAL_BUILDING)
target_compile_options(gyrocal_fuzz_lib PRIVATE ${_fuzz_common} -fsanitize=fuzzer-no-link)
target_link_libraries(gyrocal_fuzz_lib PRIVATE Eigen3::Eigen PUBLIC Threads::Threads)

foreach(_name fuzz_estimator fuzz_solver fuzz_compensator fuzz_calibration_image fuzz_estimator_state)
  add_executable(${_name} ${_name}.cpp)
  target_compile_options(${_name} PRIVATE ${_fuzz_common} -fsanitize=fuzzer -Wall -Wextra)
  target_link_options(${_name} PRIVATE -fsanitize=fuzzer,${GYROCAL_FUZZ_SANITIZERS})
  target_link_libraries(${_name} PRIVATE gyrocal_fuzz_lib m)
endforeach()
# The state harness edits the blob behind its configuration: it needs the blob's layout.
target_include_directories(fuzz_estimator_state PRIVATE ${PROJECT_SOURCE_DIR}/libgyrocal/src)
