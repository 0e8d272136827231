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

# The static library through its own pkg-config file: no -lstdc++ -lm -lpthread by hand, and
# the result must not need libgyrocal.so.
cc -std=c99 -Wall -Wextra -Werror tests/install/consumer.c \
    $(PKG_CONFIG_PATH="$libdir" pkg-config --cflags --libs gyrocal-static) -o "$prefix/consumer-pc-static"
"$prefix/consumer-pc-static"
! ldd "$prefix/consumer-pc-static" | grep -q libgyrocal || { echo "consumer-pc-static links libgyrocal.so" >&2; exit 1; }

# The README's C block, extracted and compiled exactly as written (strict C99), then driven by
# tests/install/readme_main.c against the golden calibration image, shared and static.
awk '/^## Using the C library/{s=1} s&&/^```c$/{c=1;next} c&&/^```$/{exit} c' README.md > "$prefix/readme.c"
[ -s "$prefix/readme.c" ] || { echo "no C block under '## Using the C library' in README.md" >&2; exit 1; }
for pc in gyrocal gyrocal-static; do
    cc -std=c99 -pedantic -Wall -Wextra -Werror "$prefix/readme.c" tests/install/readme_main.c \
        $(PKG_CONFIG_PATH="$libdir" pkg-config --cflags --libs $pc) -lm -o "$prefix/readme-$pc"
    LD_LIBRARY_PATH="$prefix/lib:$libdir:${LD_LIBRARY_PATH:-}" "$prefix/readme-$pc" tests/c/golden/calibration_image_v1.bin
done
echo "install test: find_package (shared, static), pkg-config (gyrocal, gyrocal-static) and README C block consumers ran"
