# Cross build for s390x Linux with Debian's cross compiler (g++-s390x-linux-gnu) and, for ctest,
# qemu-user (big endian: the target that checks the byte order rules). Used by scripts/cross-test.sh s390x.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR s390x)
set(CMAKE_C_COMPILER s390x-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER s390x-linux-gnu-g++)
set(CMAKE_FIND_ROOT_PATH /usr/s390x-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
# Eigen is header-only and architecture-independent: its CMake package comes from the host.
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
# ctest (and CMake's try_run) run target programs through qemu-user with the target's
# sysroot for the dynamic loader and libraries.
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-s390x;-L;/usr/s390x-linux-gnu)
