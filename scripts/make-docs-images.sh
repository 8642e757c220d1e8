#!/usr/bin/env bash
# Regenerate the pictures in docs/images with the built CLI (build/hanimface) and ../shared/data.
# Usage: scripts/make-docs-images.sh [BUILD_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cli=${1:-$here/build}/hanimface
data=$here/../shared/data
ict=$data/ict-facekit/FaceXModel
out=$here/docs/images
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$out"

"$cli" render "$ict/generic_neutral_mesh.obj" --title "ICT-FaceKit neutral (front)" -o "$out/ict-neutral-front.png"
"$cli" render "$ict/generic_neutral_mesh.obj" --view left --title "ICT-FaceKit neutral (left)" -o "$out/ict-neutral-left.png"
"$cli" demo --out "$tmp/demo" >/dev/null
cp "$tmp/demo/head_front.png" "$out/procedural-head-front.png"
cp "$tmp/demo/head_left.png" "$out/procedural-head-left.png"
cp "$tmp/demo/animation_frame.png" "$out/procedural-head-animation-frame.png"
# The demo's view/ page in headless chromium, worked as in the viewer test (docs/viewer.md).
if [ -f "$tmp/demo/view/index.html" ] && [ -d "$here/tests/gltf_browser/node_modules" ]; then
  node "$here/tests/gltf_browser/view.mjs" --dir "$tmp/demo/view" --out "$tmp/shots" --until 0.6 >/dev/null 2>&1
  for shot in regions loe1 play error points; do cp "$tmp/shots/view_$shot.png" "$out/view-demo-$shot.png"; done
fi

# Feature points at every level.
for loe in 1 2 3; do
  for view in front left; do
    "$cli" render "$ict/generic_neutral_mesh.obj" --points "$here/data/landmarks/ict-facekit-loe$loe.json" --view $view \
      --title "ICT-FaceKit LOE $loe feature points ($view)" -o "$out/landmarks-ict-facekit-loe$loe-$view.png"
    "$cli" render "$tmp/demo/head.obj" --points "$here/data/landmarks/procedural-head-loe$loe.json" --view $view \
      --title "procedural head LOE $loe feature points ($view)" -o "$out/landmarks-procedural-head-loe$loe-$view.png"
  done
done

# Partitions of ICT-FaceKit by each method, at LOE 3 and coarsened to LOE 1.
for method in expand geodesic hybrid cpca; do
  anim=()
  case $method in hybrid|cpca) anim=(--anim "$ict") ;; esac
  "$cli" partition "$ict/generic_neutral_mesh.obj" --points "$here/data/landmarks/ict-facekit-loe3.json" "${anim[@]}" \
    --method $method -o "$tmp/$method-loe3.json" --png "$out/partition-ict-facekit-$method-loe3.png" >/dev/null
  "$cli" partition "$ict/generic_neutral_mesh.obj" --points "$here/data/landmarks/ict-facekit-loe1.json" "${anim[@]}" \
    --method $method -o "$tmp/$method-loe1.json" --png "$out/partition-ict-facekit-$method-loe1.png" >/dev/null
done
echo "wrote $out"
