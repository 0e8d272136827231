#!/usr/bin/env bash
# Builds the libFuzzer harnesses (tests/fuzz) with clang, AddressSanitizer and Undefined-
# BehaviorSanitizer, replays every committed crash reproducer (tests/fuzz/crashes/<name>/),
# then fuzzes each harness for a bounded time starting from its committed seed corpus
# (tests/fuzz/corpus/<name>/, read only: new inputs go to a scratch directory).
# Fails if any reproducer or any fuzzing run crashes, leaks, hangs or breaks an invariant.
#
# Usage: bash scripts/fuzz.sh [SECONDS_PER_HARNESS] [HARNESS ...]
#   SECONDS_PER_HARNESS  default 60; CI uses 20; 0 = build and replay the reproducers only
#   HARNESS              estimator, solver, compensator, calibration_image, estimator_state
#                        (default: all five)
# Findings: build/fuzz/artifacts/<name>-crash-<sha1>; reproduce with
#   build/fuzz/tests/fuzz/fuzz_<name> build/fuzz/artifacts/<name>-crash-<sha1>
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
seconds="${1:-60}"
shift || true
harnesses=("$@")
[ ${#harnesses[@]} -gt 0 ] || harnesses=(estimator solver compensator calibration_image estimator_state)
case "$seconds" in
    ''|*[!0-9]*) echo "fuzz.sh: SECONDS_PER_HARNESS must be a whole number, got '$seconds'" >&2; exit 2 ;;
esac

# --- what the build needs: clang with the libFuzzer runtime, cmake, Eigen -------------------
fuzzer_runtime_ok() {
    command -v clang++ >/dev/null || return 1
    local dir
    dir=$(mktemp -d)
    printf 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char *, unsigned long) { return 0; }\n' \
        > "$dir/probe.cpp"
    clang++ -fsanitize=fuzzer,address,undefined "$dir/probe.cpp" -o "$dir/probe" >/dev/null 2>&1
    local status=$?
    rm -rf "$dir"
    return $status
}
need_apt=()
fuzzer_runtime_ok || need_apt+=(clang libclang-rt-dev)
[ -f /usr/include/eigen3/Eigen/Core ] || need_apt+=(libeigen3-dev)
command -v cmake >/dev/null || need_apt+=(cmake)
if [ ${#need_apt[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "== fuzz.sh: installing ${need_apt[*]}"
    $sudo apt-get update -qq
    # Debian 12 ships the runtime as libclang-rt-14-dev; newer releases as libclang-rt-dev.
    if ! DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need_apt[@]}"; then
        need_apt=("${need_apt[@]/libclang-rt-dev/libclang-rt-14-dev}")
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need_apt[@]}"
    fi
    fuzzer_runtime_ok || { echo "fuzz.sh: clang cannot link -fsanitize=fuzzer" >&2; exit 1; }
fi

# --- build -----------------------------------------------------------------------------------
build="$root/build/fuzz"
echo "== fuzz.sh: building the harnesses in $build"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DGYROCAL_BUILD_FUZZ=ON -DGYROCAL_BUILD_TESTS=OFF -DGYROCAL_INSTALL=OFF >/dev/null
targets=()
for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
cmake --build "$build" -j "$(nproc)" --target "${targets[@]}"

export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:allocator_may_return_null=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
artifacts="$build/artifacts"
logs="$build/logs"
mkdir -p "$artifacts" "$logs"

failed=()
for h in "${harnesses[@]}"; do
    bin="$build/tests/fuzz/fuzz_$h"
    corpus="$root/tests/fuzz/corpus/$h"
    crashes="$root/tests/fuzz/crashes/$h"
    [ -x "$bin" ] || { echo "fuzz.sh: no harness '$h'" >&2; exit 2; }

    # 1. Every reproducer committed under tests/fuzz/crashes/<name>/ must pass now.
    if [ -d "$crashes" ] && [ -n "$(ls -A "$crashes" 2>/dev/null)" ]; then
        echo "== fuzz.sh: $h: replaying $(ls -A "$crashes" | wc -l) committed reproducer(s)"
        for f in "$crashes"/*; do
            if ! ( "$bin" -runs=1 "$f" >"$logs/$h-replay.log" 2>&1 ); then
                echo "FAILED: $h reproducer $f still crashes:" >&2
                grep -E "invariant violated|runtime error|ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)" \
                    "$logs/$h-replay.log" | head -3 >&2 || tail -20 "$logs/$h-replay.log" >&2
                failed+=("$h:$(basename "$f")")
            fi
        done
    fi

    # 2. Fuzz for a bounded time from the committed corpus.
    [ "$seconds" -gt 0 ] || continue
    work=$(mktemp -d)
    if [ "$h" = estimator_state ]; then
        # Saved states are valid for the build that wrote them only: this build writes its
        # own seed blobs next to the committed ones (which another compiler would refuse early).
        GYROCAL_FUZZ_WRITE_SEEDS="$work" "$bin" >"$logs/$h-seeds.log" 2>&1 ||
            { echo "FAILED: fuzz_$h could not write its seeds:" >&2; tail -5 "$logs/$h-seeds.log" >&2; failed+=("$h:seeds"); }
    fi
    echo "== fuzz.sh: $h: fuzzing for ${seconds} s"
    set +e
    "$bin" "$work" "$corpus" -max_total_time="$seconds" -timeout=30 -rss_limit_mb=2048 \
        -max_len=8192 -print_final_stats=1 -artifact_prefix="$artifacts/$h-" >"$logs/$h.log" 2>&1
    status=$?
    set -e
    grep -E "^#[0-9]+.*(INITED|DONE)|stat::number_of_executed_units|stat::new_units_added" "$logs/$h.log" |
        awk '!seen[$0]++' || true
    if [ "$status" -ne 0 ]; then
        echo "FAILED: fuzz_$h exited with $status (full log: $logs/$h.log):" >&2
        grep -E "invariant violated|runtime error|ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|Test unit written" \
            "$logs/$h.log" | head -5 >&2 || tail -30 "$logs/$h.log" >&2
        failed+=("$h")
    fi
    rm -rf "$work"
done

if [ ${#failed[@]} -gt 0 ]; then
    echo "fuzz.sh: FAILED: ${failed[*]}" >&2
    exit 1
fi
echo "fuzz.sh: ${harnesses[*]}: no crash in ${seconds} s each"
