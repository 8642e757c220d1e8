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
cp "$tmp/demo/error_codec_rbf_ridge.png" "$out/demo-error-codec-rbf-ridge.png"
cp "$tmp/demo/retarget/identity.png" "$out/retarget-demo-identity.png"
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
# The Jin face (Web3D LOE 1): its own 43 segments, its shipped points, and the ICT-FaceKit LOE 3
# points transferred onto it with the partition they give.
jin=$data/web3d-jin-loe1/JinJawDrop.x3d
"$cli" import-x3d "$jin" -o "$tmp/jin" 2>/dev/null >/dev/null
"$cli" render "$tmp/jin/mesh.obj" --labels "$tmp/jin/labels.json" --title "Jin (JinJawDrop.x3d): its 43 LOE 1 segments" \
  -o "$out/partition-jin-segments-loe1.png"
for view in front left; do
  "$cli" render "$tmp/jin/mesh.obj" --points "$here/data/landmarks/jin-loe1.json" --view $view \
    --title "Jin LOE 1 feature points ($view)" -o "$out/landmarks-jin-loe1-$view.png"
done
"$cli" landmarks transfer --from "$ict/generic_neutral_mesh.obj" --points "$here/data/landmarks/ict-facekit-loe3.json" \
  --to "$tmp/jin/mesh.obj" -o "$tmp/jin-loe3.json" 2>/dev/null >/dev/null
"$cli" render "$tmp/jin/mesh.obj" --points "$tmp/jin-loe3.json" --title "ICT-FaceKit LOE 3 points transferred onto Jin" \
  -o "$out/transfer-ict-to-jin-loe3.png"
"$cli" partition "$tmp/jin/mesh.obj" --points "$tmp/jin-loe3.json" --method expand -o "$tmp/jin-labels.json" \
  --png "$out/partition-jin-transferred-loe3.png" >/dev/null

# Transfers onto the MediaPipe canonical face and the procedural head.
"$cli" landmarks transfer --from "$ict/generic_neutral_mesh.obj" --points "$here/data/landmarks/ict-facekit-loe3.json" \
  --to "$data/mediapipe-canonical/canonical_face_model.obj" -o "$tmp/mp-loe3.json" 2>/dev/null >/dev/null
"$cli" render "$data/mediapipe-canonical/canonical_face_model.obj" --points "$tmp/mp-loe3.json" \
  --title "ICT-FaceKit LOE 3 points transferred onto MediaPipe's face" -o "$out/transfer-ict-to-mediapipe-loe3.png"
"$cli" landmarks transfer --from "$ict/generic_neutral_mesh.obj" --points "$here/data/landmarks/ict-facekit-loe3.json" \
  --to "$tmp/demo/head.obj" -o "$tmp/head-loe3.json" 2>/dev/null >/dev/null
"$cli" render "$tmp/demo/head.obj" --points "$tmp/head-loe3.json" \
  --title "ICT-FaceKit LOE 3 points transferred onto the procedural head" -o "$out/transfer-ict-to-procedural-head-loe3.png"

# The walkthrough's recording frame: a Live Link Face-style CSV driving ICT-FaceKit, head turned.
"$cli" render "$ict/generic_neutral_mesh.obj" --anim "$ict" --weights "$here/docs/examples/recording.csv" --frame 30 \
  --title "ICT-FaceKit driven by recording.csv, frame 30" -o "$out/walkthrough-recording-frame30.png" 2>/dev/null >/dev/null
# What the tracker sees, and the closed loop's frame that moves most (docs/tracking.md; MediaPipe
# in headless chromium, tracker/'s npm packages).
p3="$here/data/landmarks/ict-facekit-loe3.json"
"$cli" landmark-map "$ict/generic_neutral_mesh.obj" --points "$p3" --png "$out/tracking-ict-paint.png" -o "$tmp/map.json" >/dev/null
"$cli" track-eval --anim "$ict" --points "$p3" --split combos -o "$tmp/te-combos" >/dev/null
cp "$tmp/te-combos/tracking-frame.png" "$out/tracking-ict-combos-frame.png"
"$cli" track-eval --anim "$ict" --points "$p3" --split leave-out:mouth -o "$tmp/te-mouth" >/dev/null
cp "$tmp/te-mouth/tracking-frame.png" "$out/tracking-ict-leave-out-mouth-frame.png"
echo "wrote $out"
