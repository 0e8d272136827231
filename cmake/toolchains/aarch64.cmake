# Cross build for aarch64 Linux with Debian's cross compiler (g++-aarch64-linux-gnu) and, for ctest,
# qemu-user (little endian, the common ARM64 nav computer). Used by scripts/cross-test.sh aarch64.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_FIND_ROOT_PATH /usr/aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
# Eigen is header-only and architecture-independent: its CMake package comes from the host.
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
# ctest (and CMake's try_run) run target programs through qemu-user with the target's
# sysroot for the dynamic loader and libraries.
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64;-L;/usr/aarch64-linux-gnu)
