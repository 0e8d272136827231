#!/usr/bin/env bash
# Mutation testing of libgyrocal (issue 14): applies each mutation of a list to the source,
# runs the suites that must catch it, restores the file, and prints the kill rate.
#
# Usage: bash scripts/mutation-test.sh [--list FILE] [--only ID[,ID...]] [--keep-going]
#   --list FILE   the mutation list (default tests/mutation/mutations.tsv, format in its header)
#   --only IDS    run only these mutation ids
#
# Each mutation is a literal one-place replacement (old text -> new text, exactly one match in
# the file, else it is reported STALE and not counted). A C/C++ mutation rebuilds the dedicated
# build dir build/mutation incrementally (library, ctest tests, the Python extension) and runs
# ctest (every test on every GYROCAL_MAX_ISA path, as .ci/run does), then its pytest subset
# against a staged copy of the package that holds the freshly built extension (so the Python
# cross-check sees the mutated C); a Python mutation runs only its pytest subset. KILLED = some
# suite failed (or timed out); SURVIVED = all passed. The tree is restored after every
# mutation, also on Ctrl-C.
#
# Not part of .ci/run: ~1-2 minutes per C mutation and ~20-40 s per Python mutation on the
# 2-core development machine (about an hour for the whole list). Needs the test extras
# (pip install ".[test]") and pybind11 (installed here if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
list="$root/tests/mutation/mutations.tsv"
only=""
while [ $# -gt 0 ]; do
    case "$1" in
        --list) list="$2"; shift ;;
        --only) only="$2"; shift ;;
        -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
        *) echo "mutation-test.sh: unknown argument $1" >&2; exit 2 ;;
    esac
    shift
done
python=${PYTHON:-python3}
build="$root/build/mutation"
pkg="$build/pkg"
logs="$build/logs"
mkdir -p "$logs"
jobs=$(nproc)

$python -c "import pybind11" 2>/dev/null || $python -m pip install --quiet pybind11
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGYROCAL_BUILD_TESTS=ON \
    -DGYROCAL_BUILD_PYTHON=ON -DGYROCAL_INSTALL=OFF \
    -Dpybind11_DIR="$($python -m pybind11 --cmakedir)" >/dev/null

build_all() { cmake --build "$build" -j "$jobs" >"$logs/build.log" 2>&1 </dev/null; }
stage() {
    mkdir -p "$pkg"
    rm -rf "$pkg/gyrocal"
    cp -r "$root/python/gyrocal" "$pkg/gyrocal"
    find "$pkg/gyrocal" -name __pycache__ -prune -exec rm -rf {} +
    cp "$build"/bindings/_core*.so "$pkg/gyrocal/"
}
run_ctest() { ctest --test-dir "$build" -j "$jobs" --timeout 300 --stop-on-failure >"$logs/ctest.log" 2>&1 </dev/null; }
run_pytest() {  # $1: space-separated test paths relative to tests/python ("-" = none)
    [ "$1" = "-" ] && return 0
    # shellcheck disable=SC2086
    (cd "$root/tests/python" && PYTHONPATH="$pkg" PYTHONDONTWRITEBYTECODE=1 \
        timeout 1800 $python -m pytest -x -q -p no:cacheprovider $1 >"$logs/pytest.log" 2>&1 </dev/null)
}

# Literal replacement: exit 0 applied, 3 stale (not exactly one match).
apply() {  # file old new
    $python - "$@" <<'EOF'
import re, sys
def unescape(s):  # the list writes newline, tab and backslash as \n, \t, \\
    return re.sub(r"\\(.)", lambda m: {"n": "\n", "t": "\t"}.get(m.group(1), m.group(1)), s)
path, old, new = sys.argv[1], unescape(sys.argv[2]), unescape(sys.argv[3])
text = open(path).read()
if text.count(old) != 1:
    sys.exit(3)
open(path, "w").write(text.replace(old, new))
EOF
}

backup=""
target=""
restore() {
    if [ -n "$backup" ] && [ -f "$backup" ]; then cp "$backup" "$target"; rm -f "$backup"; fi
    backup=""
}
trap 'restore; echo "interrupted: $target restored" >&2; exit 130' INT TERM
trap 'restore' EXIT

echo "== baseline: the unmutated tree must pass"
start=$(date +%s)
build_all || { echo "baseline build failed, see $logs/build.log" >&2; exit 1; }
stage
run_ctest || { echo "baseline ctest failed, see $logs/ctest.log" >&2; exit 1; }
# The pytest subsets of the mutations that will run (all, or those of --only).
baseline_py=$(awk -F'\t' -v only=",$only," '!/^#/ && NF >= 5 && $3 != "-" &&
    (only == ",," || index(only, "," $1 ",")) {print $3}' "$list" | tr ' ' '\n' | sort -u | tr '\n' ' ')
[ -n "${baseline_py// /}" ] || baseline_py="-"
run_pytest "$baseline_py" || { echo "baseline pytest failed, see $logs/pytest.log" >&2; exit 1; }
echo "   baseline ok ($(( $(date +%s) - start )) s)"

killed=0 survived=0 stale=0
survivors=()
while IFS=$'\t' read -r id file tests old new; do
    case "$id" in ''|\#*) continue ;; esac
    if [ -n "$only" ] && [[ ",$only," != *",$id,"* ]]; then continue; fi
    t0=$(date +%s)
    target="$root/$file"
    backup="$build/backup.$$"
    cp "$target" "$backup"
    if ! apply "$target" "$old" "$new"; then
        restore
        stale=$((stale + 1))
        printf '%-28s STALE (the text to replace is not exactly once in %s)\n' "$id" "$file"
        continue
    fi
    verdict=SURVIVED
    case "$file" in
        *.c|*.cpp|*.hpp|*.h)
            if ! build_all; then verdict="KILLED (build)"
            elif ! run_ctest; then verdict="KILLED (ctest)"
            else stage; run_pytest "$tests" || verdict="KILLED (pytest)"; fi ;;
        *.py)
            stage
            run_pytest "$tests" || verdict="KILLED (pytest)" ;;
        *) verdict="SKIPPED" ;;
    esac
    restore
    if [[ "$verdict" == KILLED* ]]; then killed=$((killed + 1)); else survived=$((survived + 1)); survivors+=("$id"); fi
    printf '%-28s %-16s %4d s  %s\n' "$id" "$verdict" "$(( $(date +%s) - t0 ))" "$file"
done <"$list"

# Leave the build dir matching the restored tree.
build_all || true
total=$((killed + survived))
echo
echo "mutations run: $total, killed: $killed, survived: $survived, stale: $stale"
if [ "$total" -gt 0 ]; then
    echo "kill rate: $(( 100 * killed / total )) % ($killed/$total) in $(( $(date +%s) - start )) s"
fi
if [ ${#survivors[@]} -gt 0 ]; then echo "survivors: ${survivors[*]}"; fi
