# A consumer of the installed package, the way an integrator's project finds it.
cmake_minimum_required(VERSION 3.18)
project(gyrocal_consumer C)
find_package(gyrocal 0.1 CONFIG REQUIRED)
add_executable(consumer consumer.c)
target_link_libraries(consumer PRIVATE gyrocal::gyrocal m)
add_executable(consumer_static consumer.c)
target_link_libraries(consumer_static PRIVATE gyrocal::gyrocal_static m)
