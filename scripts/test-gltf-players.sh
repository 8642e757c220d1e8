#!/usr/bin/env bash
# The glTF player checks at full size (docs/gltf.md): ICT-FaceKit encoded at LOE 3 (419 morph
# targets) instead of LOE 1 in three.js and X_ITE, compressed in three.js (Blender imports LOE 3
# in ctest too), with the validator and the viewer tests beside them. ctest runs the same tests at the smaller size to keep CI short.
# Usage: scripts/test-gltf-players.sh [BUILD_DIR]   (default: build, built by scripts/test.sh or build.sh)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
HANIMFACE_LONG_PLAYER_TESTS=1 "$build/hanimface_tests" \
  --gtest_filter='GltfValidator.*:*GltfPlayers*:GltfBlender.*:GltfView.*:GltfCompressed.*'
