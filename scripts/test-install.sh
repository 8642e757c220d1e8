#!/usr/bin/env bash
# Installs a built tree into a temporary prefix, then builds the README's C++ example as a project
# of its own against it (find_package(hanimface), examples/consumer) and runs it on ICT-FaceKit
# when ../shared/data is there.
# Usage: scripts/test-install.sh BUILD_DIR
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=$(cd "${1:?usage: scripts/test-install.sh BUILD_DIR}" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build" --prefix "$work/prefix" >/dev/null
mkdir -p "$work/consumer"
# The first ```cpp block of the README is the example.
awk '/^```cpp$/ {on = 1; next} on && /^```$/ {exit} on {print}' "$here/README.md" > "$work/consumer/main.cpp"
if [ ! -s "$work/consumer/main.cpp" ]; then
  echo "test-install: README.md has no \`\`\`cpp block" >&2
  exit 1
fi
cmake -S "$here/examples/consumer" -B "$work/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$work/prefix" >/dev/null
cmake --build "$work/consumer" >/dev/null
ict="$here/../shared/data/ict-facekit/FaceXModel"
if [ -d "$ict" ]; then
  "$work/consumer/consumer" "$ict"
else
  echo "test-install: ../shared/data not found: the example was built, not run"
fi
echo "test-install: find_package(hanimface) from an installed tree and the README example: ok"
