#!/usr/bin/env bash
# Installs the C library from a build tree into a scratch prefix and builds a tiny consumer
# with find_package(gyrocal CONFIG) (shared and static) and with pkg-config, then runs them.
# Usage: bash scripts/test_install.sh BUILD_DIR
set -euo pipefail
cd "$(dirname "$0")/.."
build="$1"
prefix=$(mktemp -d)
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build" --prefix "$prefix" >/dev/null
cmake -S tests/install -B "$prefix/consumer-build" -DCMAKE_PREFIX_PATH="$prefix" >/dev/null
cmake --build "$prefix/consumer-build" >/dev/null
LD_LIBRARY_PATH="$prefix/lib:${LD_LIBRARY_PATH:-}" "$prefix/consumer-build/consumer"
"$prefix/consumer-build/consumer_static"
libdir=$(find "$prefix" -name gyrocal.pc -printf '%h\n' | head -1)
PKG_CONFIG_PATH="$libdir" cc -std=c99 -Wall -Wextra -Werror tests/install/consumer.c \
    $(PKG_CONFIG_PATH="$libdir" pkg-config --cflags --libs gyrocal) -lm -o "$prefix/consumer-pc"
LD_LIBRARY_PATH="$prefix/lib:$libdir:${LD_LIBRARY_PATH:-}" "$prefix/consumer-pc"
echo "install test: find_package (shared, static) and pkg-config consumers ran"
