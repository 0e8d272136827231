#!/usr/bin/env bash
# Packaging test: `python -m build` makes the sdist and, from the sdist, the wheel (so a file
# missing from the sdist fails here), with Eigen taken from the cmeel-eigen build requirement
# as on a machine without a system Eigen; the wheel is then installed into a clean venv and
# the pytest suite runs against it, from outside the source tree.
# Usage: bash scripts/test_wheel.sh [DIST_DIR]   (DIST_DIR keeps the sdist and wheel)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
dist="${1:-$work/dist}"

python3 -m pip install --quiet build
echo "== [$SECONDS s] python -m build (sdist, then the wheel from it; Eigen from cmeel-eigen)"
python3 -m build --outdir "$dist" -Ccmake.define.GYROCAL_EIGEN_FROM=cmeel "$root" >"$work/build.log" 2>&1 \
    || { tail -40 "$work/build.log"; exit 1; }
sdist=$(ls "$dist"/gyrocal-*.tar.gz)
wheel=$(ls "$dist"/gyrocal-*.whl)
grep -q "Eigen .* from cmeel-eigen" "$work/build.log" \
    || { echo "test_wheel: the build did not take Eigen from cmeel-eigen" >&2; exit 1; }
# (listed to a file first: grep -q closing the pipe early would fail tar under pipefail)
tar -tzf "$sdist" >"$work/sdist.txt"
grep -q '^gyrocal-[^/]*/LICENSE$' "$work/sdist.txt" || { echo "test_wheel: LICENSE missing from $sdist" >&2; exit 1; }
echo "built $(basename "$sdist") $(basename "$wheel")"

echo "== [$SECONDS s] clean venv: install the wheel, run pytest against it"
# Debian's system python3 has no ensurepip without python3-venv: fall back to virtualenv.
if ! python3 -m venv "$work/venv" >/dev/null 2>&1; then
    rm -rf "$work/venv"
    python3 -m pip install --quiet virtualenv
    python3 -m virtualenv --quiet "$work/venv"
fi
"$work/venv/bin/python" -m pip install --quiet "${wheel}[test]"
cd "$work"
set +e
# Not the whole suite: scripts/test.sh (CI's first step) ran it on the same sources. The wheel
# differs from that build in its Eigen (cmeel-eigen), its build driver (scikit-build-core)
# and the files it ships, so what runs here is: every module installed and importable, the
# version and licence metadata (test_packaging), the bindings and the headers' constants, the
# high-level API and the CLI with its demo, the calibration image, and the C estimator against
# the numpy reference at 1e-10 on the native dispatch path (test_cross_check). The ISA
# reruns of the cross-check (test_cross_check_isa, ~6 min here) stay in test.sh only.
tests=(test_packaging.py test_single_source.py test_bindings.py test_api.py test_cli.py
       test_calibration_image.py test_cross_check.py)
"$work/venv/bin/python" -m pytest -q -p no:cacheprovider -n auto --dist worksteal \
    "${tests[@]/#/$root/tests/python/}"
status=$?
set -e
[ "$status" -ne 5 ] || { echo "pytest collected no tests: that is a failure here" >&2; exit 1; }
exit "$status"
