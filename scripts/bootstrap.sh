#!/usr/bin/env bash
# Installs what building libgyrocal needs on a fresh Debian/Ubuntu machine, then the Python
# package (which builds the C library and the extension). Usage: bash scripts/bootstrap.sh [extras]
#   extras: pip extras to add, e.g. "test" or "plot,hdf5" (default "plot").
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-plot}"

need_apt=()
[ -f /usr/include/eigen3/Eigen/Core ] || need_apt+=(libeigen3-dev)
command -v cmake >/dev/null || need_apt+=(cmake)
command -v c++ >/dev/null || need_apt+=(g++)
command -v pkg-config >/dev/null || need_apt+=(pkg-config)
if [ ${#need_apt[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need_apt[@]}"
fi
python3 -m pip install --quiet ".[${extras}]"
# pyenv installs console scripts behind shims that need a rehash to appear on PATH.
if command -v pyenv >/dev/null; then pyenv rehash || true; fi
echo "gyrocal $(python3 -c 'import gyrocal; print(gyrocal.__version__)') installed"
