# One executable per concern: every tests/c/test_*.c is a test, linked against the shared
# library the way an integrator would link it (test_compensator: the static one, below).
file(GLOB GYROCAL_C_TESTS CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.c")
foreach(_source IN LISTS GYROCAL_C_TESTS)
  get_filename_component(_name ${_source} NAME_WE)
  add_executable(${_name} ${_source} testing.c signals.c)
  target_include_directories(${_name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${_name} PRIVATE -Wall -Wextra -Wpedantic)
  if(_name STREQUAL "test_compensator")
    # It selects kernels through internal/compensator_testing.h, a hook the shared library
    # does not export (it is no part of the ABI): this one test links the static library.
    target_link_libraries(${_name} PRIVATE gyrocal_static Threads::Threads m)
    target_include_directories(${_name} PRIVATE ${PROJECT_SOURCE_DIR}/libgyrocal/src)
  else()
    target_link_libraries(${_name} PRIVATE gyrocal::gyrocal Threads::Threads m)
  endif()
  add_test(NAME ${_name} COMMAND ${_name} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  # The same test on each narrower dispatch path (internal/cpu_dispatch.hpp), so a machine
  # with AVX-512 also checks the AVX2, SSE2 and portable kernels. Other CPUs have the portable
  # path only (scripts/cross-test.sh): the variants would repeat the same run.
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
    foreach(_isa avx2 baseline portable)
      add_test(NAME ${_name}.${_isa} COMMAND ${_name} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
      set_tests_properties(${_name}.${_isa} PROPERTIES ENVIRONMENT GYROCAL_MAX_ISA=${_isa})
    endforeach()
  endif()
endforeach()
