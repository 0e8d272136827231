#!/usr/bin/env bash
# Builds and runs every test of libgyrocal on this machine: the C library with -Wall -Wextra
# and its ctest suite, then the Python package with its pytest suite.
# Usage: bash scripts/test.sh            (installs what is missing, then tests)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
build="${GYROCAL_BUILD_DIR:-$root/build/ctest}"

bash scripts/bootstrap.sh --c-tools test

echo "== [$SECONDS s] C library and ctest ($build)"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_COMPILE_WARNING_AS_ERROR=ON >/dev/null
cmake --build "$build" -j "$(nproc)"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)"

echo "== [$SECONDS s] installed package: find_package and pkg-config consumers"
bash scripts/test_install.sh "$build"

echo "== [$SECONDS s] Python package and pytest"
# Run from outside the source tree so the installed package (with its extension) is tested.
# One pytest-xdist worker per CPU (worksteal: the few 20-40 s tests do not leave a worker
# idle at the end); measured 476 s -> 301 s on the 2-core machine (docs/performance.md).
set +e
(cd "$root/tests/python" && python3 -m pytest -q -p no:cacheprovider -n auto --dist worksteal "$root/tests/python")
status=$?
set -e
if [ "$status" -eq 5 ]; then
    echo "pytest collected no tests: that is a failure here" >&2
    exit 1
fi
exit "$status"
