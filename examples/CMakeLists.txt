# Examples an integrator can copy: built as strict C99 against the shared library the way an
# application links it, and run by ctest (docs/integration.md walks through nav_loop.c).
add_executable(nav_loop nav_loop.c)
set_target_properties(nav_loop PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(nav_loop PRIVATE -Wall -Wextra -Wpedantic)
target_link_libraries(nav_loop PRIVATE gyrocal::gyrocal Threads::Threads m)
set(_golden ${PROJECT_SOURCE_DIR}/tests/c/golden)
add_test(NAME example_nav_loop
         COMMAND nav_loop ${_golden}/calibration_image_v1.bin ${_golden}/calibration_image_v1_b.bin)
