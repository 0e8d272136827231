# C benchmarks (option GYROCAL_BUILD_BENCH). bench_estimator links the shared library, the way
# an integrator links it; bench_compensation links the static one, because its --kernel option
# uses the library's internal test hook, which the shared library does not export (it is no
# part of the ABI). Built with the project's build type (scripts/bench.sh uses Release).
# compare_builds dlopen()s two builds of the shared library given on its command line.
# They time nothing in ctest: run them by hand or with scripts/bench.sh.
foreach(_bench bench_compensation bench_estimator compare_builds)
  add_executable(${_bench} ${_bench}.c)
  target_compile_options(${_bench} PRIVATE -Wall -Wextra -Wpedantic)
  target_compile_definitions(${_bench} PRIVATE _GNU_SOURCE)
endforeach()
target_link_libraries(bench_estimator PRIVATE gyrocal::gyrocal m)
target_link_libraries(bench_compensation PRIVATE gyrocal_static m)
target_include_directories(compare_builds PRIVATE ${PROJECT_SOURCE_DIR}/libgyrocal/include)
target_link_libraries(compare_builds PRIVATE ${CMAKE_DL_LIBS} m)
target_include_directories(bench_compensation PRIVATE ${PROJECT_SOURCE_DIR}/libgyrocal/src)
