#!/usr/bin/env bash
# Install the dependencies, build everything and run every test: the Release build (tests and
# benchmarks compiled), then the same tests under AddressSanitizer + UndefinedBehaviorSanitizer
# (clang), whose build also runs each reader's fuzz target briefly (scripts/fuzz.sh runs them longer).
# Usage: scripts/test.sh [--no-sanitize]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
sanitize=1
for arg in "$@"; do
  case "$arg" in
    --no-sanitize) sanitize=0 ;;
    *) echo "usage: scripts/test.sh [--no-sanitize]" >&2; exit 2 ;;
  esac
done
bash "$here/scripts/install-deps.sh"
if [ ! -d "$here/../shared/data" ]; then
  echo "test: ../shared/data not found: tests on real data will be skipped"
fi

# The browser and validator tests' node packages (pinned by the committed package-lock.json files).
if command -v npm >/dev/null 2>&1; then
  for d in tests/x3d_browser tests/gltf_browser; do
    (cd "$here/$d" && npm ci --no-audit --no-fund --loglevel=error)
  done
else
  echo "test: npm not found: the X_ITE, three.js and glTF-Validator tests will be skipped"
fi

echo "== Release build"
# Tests and benchmarks named explicitly: scripts/demo.sh configures the same folder without them,
# and CMake would keep that choice.
bash "$here/scripts/build.sh" "$here/build" -DCMAKE_BUILD_TYPE=Release -DHANIMFACE_BUILD_TESTS=ON -DHANIMFACE_BUILD_BENCH=ON \
  -DHANIMFACE_BUILD_EXPERIMENTS=ON
(cd "$here/build" && ctest --output-on-failure --no-tests=error -j "$(nproc)")
echo "== find_package(hanimface) from an installed tree, and the README's C++ example"
bash "$here/scripts/test-install.sh" "$here/build"

if [ "$sanitize" = 1 ]; then
  echo "== ASan + UBSan build (clang; also the fuzz targets)"
  # Generic x86-64 here (NATIVE=OFF): the decoder's portable kernel is tested too, not only AVX2.
  # One build serves the tests and the fuzz targets (HANIMFACE_FUZZ adds coverage instrumentation).
  bash "$here/scripts/build.sh" "$here/build-sanitize" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DHANIMFACE_SANITIZE=ON -DHANIMFACE_FUZZ=ON -DHANIMFACE_BUILD_TESTS=ON -DHANIMFACE_BUILD_BENCH=OFF -DHANIMFACE_NATIVE=OFF
  (cd "$here/build-sanitize" && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --output-on-failure --no-tests=error -j "$(nproc)")
  echo "== Fuzz targets: replay every seed and regression input, then 10 s of fuzzing each"
  bash "$here/scripts/fuzz.sh" --build "$here/build-sanitize" --time 10
fi
