#!/usr/bin/env bash
# Install the dependencies, build hanimface (Release) and run `hanimface demo` on the embedded head.
# Usage: scripts/demo.sh [OUT_DIR]   (default: ./hanimface-demo)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/scripts/install-deps.sh" --demo
bash "$here/scripts/build.sh" "$here/build" -DCMAKE_BUILD_TYPE=Release -DHANIMFACE_BUILD_TESTS=OFF -DHANIMFACE_BUILD_BENCH=OFF
"$here/build/hanimface" demo --out "${1:-hanimface-demo}"
