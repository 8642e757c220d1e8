#!/usr/bin/env bash
# Configure and build into a folder. Usage: scripts/build.sh BUILD_DIR [extra cmake args...]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:?usage: scripts/build.sh BUILD_DIR [cmake args...]}
shift
jobs=${HANIMFACE_JOBS:-$(nproc)}
cmake -S "$here" -B "$build" -G Ninja "$@" >/dev/null
cmake --build "$build" -j "$jobs"
