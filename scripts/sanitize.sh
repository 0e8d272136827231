#!/usr/bin/env bash
# Builds the C library and its tests with the given sanitizers and runs ctest.
# Usage: bash scripts/sanitize.sh address,undefined   |   bash scripts/sanitize.sh thread
set -euo pipefail
cd "$(dirname "$0")/.."
sanitizers="${1:-address,undefined}"
build="build/sanitize-${sanitizers//,/-}"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGYROCAL_SANITIZE="$sanitizers" >/dev/null
cmake --build "$build" -j "$(nproc)"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export TSAN_OPTIONS=halt_on_error=1
# ThreadSanitizer looks for races, which do not depend on the SIMD path: it runs each test on
# the native path only, not again under every GYROCAL_MAX_ISA cap (the .avx2, .baseline and
# .portable copies were 3/4 of its 530 s ctest). ASan and UBSan run them all.
exclude=()
[ "$sanitizers" != "thread" ] || exclude=(-E '[.](avx2|baseline|portable)$')
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" "${exclude[@]}"
