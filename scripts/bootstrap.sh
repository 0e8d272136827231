#!/usr/bin/env bash
# Installs the Python package gyrocal from this checkout (`pip install .`, which builds the C
# library and the extension). pip fetches the build's tools itself: Eigen (cmeel-eigen, used
# only where there is no system Eigen), and CMake and Ninja where the machine has none. So the
# only system package this path may need is a C++17 compiler, installed with apt (sudo unless
# root) only when there is none.
#
# --c-tools adds what the C-only path needs (scripts/test.sh builds with plain cmake and checks
# the installed package with pkg-config): cmake, Eigen 3.4 and pkg-config, from apt where missing.
#
# Usage: bash scripts/bootstrap.sh [--c-tools] [extras]
#   extras: pip extras to add, e.g. "test" or "sim,plot,hdf5" (default "sim,plot": the
#   simulator and the demo's plot).
set -euo pipefail
cd "$(dirname "$0")/.."
c_tools=0
if [ "${1:-}" = "--c-tools" ]; then
    c_tools=1
    shift
fi
extras="${1:-sim,plot}"

need_apt=()
command -v c++ >/dev/null || need_apt+=(g++)
if [ "$c_tools" -eq 1 ]; then
    [ -f /usr/include/eigen3/Eigen/Core ] || need_apt+=(libeigen3-dev)
    command -v cmake >/dev/null || need_apt+=(cmake)
    command -v pkg-config >/dev/null || need_apt+=(pkg-config)
fi
if [ ${#need_apt[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "bootstrap: installing ${need_apt[*]} with apt-get"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need_apt[@]}"
fi
python3 -m pip install --quiet ".[${extras}]"
# pyenv installs console scripts behind shims that need a rehash to appear on PATH.
if command -v pyenv >/dev/null; then pyenv rehash || true; fi
echo "gyrocal $(python3 -c 'import gyrocal; print(gyrocal.__version__)') installed"
