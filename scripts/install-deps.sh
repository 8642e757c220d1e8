#!/usr/bin/env bash
# Installs the Debian 12 packages hanimface builds and tests with. Idempotent: packages already
# present are left alone, and apt-get runs only when something is missing.
# Usage: scripts/install-deps.sh [--demo]   (--demo: only what building the CLI needs, for scripts/demo.sh)
set -euo pipefail

demo=0
for arg in "$@"; do
  case "$arg" in
    --demo) demo=1 ;;
    *) echo "usage: scripts/install-deps.sh [--demo]" >&2; exit 2 ;;
  esac
done

# The library and the command-line tool.
packages=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev libspectra-dev libtinygltf-dev libmeshoptimizer-dev libpugixml-dev libnanoflann-dev
  libcli11-dev libfmt-dev libtbb-dev nlohmann-json3-dev libstb-dev
)
if [ "$demo" = 0 ]; then
  packages+=(
    # Tests and benchmarks.
    libtinyobjloader-dev libgtest-dev libgmock-dev libbenchmark-dev libspdlog-dev
    libxml2-utils jq
    # The sanitizer build and the fuzz targets (scripts/fuzz.sh): clang with libFuzzer's runtime.
    clang libclang-rt-14-dev
    # X3D export tests: xmllint (above) and X_ITE in headless chromium, driven from node
    # (tests/x3d_browser; playwright-core uses this chromium and never downloads a browser).
    chromium
    # `hanimface track VIDEO` extracts the frames with ffmpeg (optional at run time; its test skips
    # without it).
    ffmpeg
    # glTF export tests: Blender's glTF importer, run headless (tests/blender). About 135 s to
    # install on this project's machine, most of it downloading. Blender runs Debian's python3,
    # and its glTF importer and tests/blender/check_gltf.py import numpy, which the blender package
    # does not pull in.
    blender python3-numpy
  )
fi
# Node.js and npm (the viewer's three.js is an npm package; the browser tests are node scripts):
# Debian's packages unless a node with npm is already installed (a NodeSource nodejs, as on the CI
# machines, bundles npm and conflicts with Debian's npm package).
if ! { command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1; }; then
  packages+=(nodejs npm)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
else
  echo "install-deps: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The viewer's JavaScript (three.js, pinned by viewer/package-lock.json), which the build copies
# beside the executable for `hanimface view`: installed when missing or not the pinned version.
viewer=$(cd "$(dirname "$0")/.." && pwd)/viewer
pinned=$(node -p "require('$viewer/package-lock.json').packages['node_modules/three'].version")
present=$(node -p "try { require('$viewer/node_modules/three/package.json').version } catch (e) { '' }")
if [ "$pinned" != "$present" ]; then
  (cd "$viewer" && npm ci --no-audit --no-fund --loglevel=error)
fi

# The face tracker `hanimface track` runs (MediaPipe Face Mesh with its models, and playwright-core,
# pinned by tracker/package-lock.json; it uses Debian's chromium above and downloads no browser).
# The demo does not track: only the tests' install fetches it.
if [ "$demo" = 0 ]; then
  tracker=$(cd "$(dirname "$0")/.." && pwd)/tracker
  pinned=$(node -p "require('$tracker/package-lock.json').packages['node_modules/@mediapipe/face_mesh'].version")
  present=$(node -p "try { require('$tracker/node_modules/@mediapipe/face_mesh/package.json').version } catch (e) { '' }")
  if [ "$pinned" != "$present" ] || [ ! -f "$tracker/node_modules/playwright-core/package.json" ]; then
    (cd "$tracker" && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi
