#!/usr/bin/env bash
# Benchmarks of libgyrocal against their baselines (SPEC section 9, docs/performance.md):
# builds the C benchmarks in Release with -DGYROCAL_BUILD_BENCH=ON into build/bench, runs them
# and the Python benchmark pinned to one CPU with single-threaded BLAS, and prints the ratio
# tables (markdown). Every number is a ratio against a baseline measured in the same process,
# interleaved; nothing here is a pass/fail test. About 1-2 minutes on the development machine
# (the budget is 10).
#
# Usage: bash scripts/bench.sh [--quick] [--cpu N] [--rebuild-python]
#   --quick           fewer repetitions and sizes (a smoke run, ~20 s)
#   --cpu N           the CPU to pin to (default 0)
#   --rebuild-python  pip install --no-build-isolation -e . first (when the installed
#                     extension is older than the library sources)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
build="${GYROCAL_BENCH_BUILD_DIR:-$root/build/bench}"
cpu=0
quick=()
rebuild_python=0
while [ $# -gt 0 ]; do
    case "$1" in
        --quick) quick=(--quick) ;;
        --cpu) cpu="$2"; shift ;;
        --rebuild-python) rebuild_python=1 ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        *) echo "bench.sh: unknown argument $1" >&2; exit 2 ;;
    esac
    shift
done

export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
pin() {
    if command -v taskset >/dev/null 2>&1; then taskset -c "$cpu" "$@"; else "$@"; fi
}
start=$(date +%s)

echo "# libgyrocal benchmarks ($(date -u +%Y-%m-%dT%H:%MZ))"
echo
echo "## Machine"
echo
echo '```'
lscpu | grep -E '^(Model name|CPU family|Model|CPU\(s\)|Thread\(s\) per core|Core\(s\) per socket|Hypervisor vendor|L1d|L2|L3)' || true
simd=$(grep -m1 -o -w -E 'avx2|avx512f' /proc/cpuinfo | sort -u | tr '\n' ' ' || true)
echo "SIMD: ${simd:-SSE2 only}; memory: $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo)"
echo "transparent huge pages: $(cat /sys/kernel/mm/transparent_hugepage/enabled 2>/dev/null || echo unknown)"
echo "libc: $(ldd --version 2>/dev/null | head -n 1)"
echo "compiler: $(cc --version | head -n 1)"
echo "cmake: $(cmake --version | head -n 1)"
python3 -c 'import sys, numpy, scipy; print("python", sys.version.split()[0], "numpy", numpy.__version__, "scipy", scipy.__version__)'
echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
dirty=$(git status --porcelain -- libgyrocal bindings python CMakeLists.txt 2>/dev/null || true)
if [ -n "$dirty" ]; then
    echo "uncommitted library changes in the tree (measured as they are):"
    echo "$dirty"
fi
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg) (other work on the machine inflates times; ratios are interleaved)"
echo "pinned to cpu $cpu; OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=MKL_NUM_THREADS=1"
echo '```'
echo

echo "## Build ($build, Release)" >&2
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGYROCAL_BUILD_BENCH=ON \
    -DGYROCAL_BUILD_TESTS=OFF -DGYROCAL_INSTALL=OFF >/dev/null
cmake --build "$build" -j "$(nproc)" --target bench_compensation bench_estimator >&2

if [ "$rebuild_python" -eq 1 ]; then
    echo "## pip install --no-build-isolation -e $root" >&2
    python3 -m pip install -q --no-build-isolation -e "$root" >&2
fi
# The Python benchmark measures the installed extension: warn when it predates the sources.
ext=$(cd / && python3 -c 'import gyrocal._core as c; print(c.__file__)' 2>/dev/null || true)
if [ -z "$ext" ]; then
    echo "bench.sh: gyrocal is not importable; run pip install --no-build-isolation -e $root" >&2
    exit 1
fi
newest=$(find "$root/libgyrocal" "$root/bindings" -type f -newer "$ext" | head -n 1)
if [ -n "$newest" ]; then
    echo "WARNING: the installed extension $ext is older than $newest;" \
         "the Python numbers measure the old build (use --rebuild-python)."
    echo
fi

echo "# C: compensation (bench/bench_compensation.c)"
echo
pin "$build/bench/bench_compensation" "${quick[@]}"
echo
echo "# C: estimator push (bench/bench_estimator.c)"
echo
pin "$build/bench/bench_estimator" "${quick[@]}"
echo
echo "# Python (bench/bench_python.py)"
echo
# From outside the source tree, so the installed package (with its extension) is measured.
(cd / && pin python3 "$root/bench/bench_python.py" "${quick[@]}")
echo "total: $(( $(date +%s) - start )) s"
