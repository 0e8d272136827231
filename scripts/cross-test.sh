#!/usr/bin/env bash
# Cross-builds the C library, every C test (tests/c) and the example (examples/) for another
# CPU with Debian's cross compiler and runs ctest under qemu-user.
#   aarch64  little-endian ARM64, the common nav computer CPU
#   s390x    big endian: checks the byte order rules (the calibration image written on
#            x86-64, tests/c/golden/calibration_image_v1.bin, must read back bitwise)
# Neither has the x86 kernels, so every dispatched kernel runs its portable path natively.
# Every test runs at its full size under emulation (measured: about 1.5 min per target on a
# 2-core machine, build included; docs/reliability.md).
# Usage: bash scripts/cross-test.sh aarch64|s390x     (installs what is missing with apt)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
arch="${1:-}"
case "$arch" in
    aarch64|s390x) ;;
    *) echo "usage: $0 aarch64|s390x" >&2; exit 2 ;;
esac

# --- what the build needs: the cross compiler, qemu-user, cmake, Eigen ---------------------
need_apt=()
command -v "$arch-linux-gnu-g++" >/dev/null || need_apt+=("g++-$arch-linux-gnu")
command -v "qemu-$arch" >/dev/null || need_apt+=(qemu-user)
command -v cmake >/dev/null || need_apt+=(cmake)
[ -f /usr/share/eigen3/cmake/Eigen3Config.cmake ] || need_apt+=(libeigen3-dev)
if [ ${#need_apt[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "== cross-test.sh: installing ${need_apt[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq -o DPkg::Lock::Timeout=600 "${need_apt[@]}"
fi

build="$root/build/cross-$arch"
echo "== cross-test.sh: building for $arch in $build"
cmake -S "$root" -B "$build" -DCMAKE_TOOLCHAIN_FILE="$root/cmake/toolchains/$arch.cmake" \
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
    -DGYROCAL_BUILD_TESTS=ON -DGYROCAL_INSTALL=OFF >/dev/null
cmake --build "$build" -j "$(nproc)"
file "$build/tests/c/test_calibration_image" | sed "s|$build/||"

echo "== cross-test.sh: ctest under qemu-$arch"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" --timeout 600
