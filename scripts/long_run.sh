#!/usr/bin/env bash
# Long-run measurement (manual, not CI; minutes): builds the C library in Release and
# bench/long_run.c against it, then streams 1e9 samples through the ls estimator, printing
# resident memory every 1e8 samples and the coupling error against the analytic truth.
# Exits non-zero if memory grew or the estimate is off. docs/reliability.md has the output.
# Usage: bash scripts/long_run.sh [--samples N] [--method ls|paper]
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
build="$root/build/long-run"

need_apt=()
[ -f /usr/include/eigen3/Eigen/Core ] || need_apt+=(libeigen3-dev)
command -v cmake >/dev/null || need_apt+=(cmake)
command -v c++ >/dev/null || need_apt+=(g++)
if [ ${#need_apt[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need_apt[@]}"
fi

cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGYROCAL_BUILD_TESTS=OFF \
    -DGYROCAL_INSTALL=OFF >/dev/null
cmake --build "$build" -j "$(nproc)" --target gyrocal
cc -std=c99 -O2 -Wall -Wextra -I"$root/libgyrocal/include" "$root/bench/long_run.c" \
    -L"$build" -lgyrocal -lm -Wl,-rpath,"$build" -o "$build/long_run"
echo "== $(uname -m), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
"$build/long_run" "$@" | tee "$build/long_run.txt"
