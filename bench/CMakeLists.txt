# C benchmarks (option GYROCAL_BUILD_BENCH). Linked against the shared library, the way an
# integrator links it; built with the project's build type (scripts/bench.sh uses Release).
# They time nothing in ctest: run them by hand or with scripts/bench.sh.
foreach(_bench bench_compensation bench_estimator)
  add_executable(${_bench} ${_bench}.c)
  target_compile_options(${_bench} PRIVATE -Wall -Wextra -Wpedantic)
  target_compile_definitions(${_bench} PRIVATE _GNU_SOURCE)
  target_link_libraries(${_bench} PRIVATE gyrocal::gyrocal m)
endforeach()
# bench_compensation --kernel uses the library's internal test hook.
target_include_directories(bench_compensation PRIVATE ${PROJECT_SOURCE_DIR}/libgyrocal/src)
