#!/usr/bin/env bash
# The evaluation tables of docs/eval.md and docs/eval.json: every method of `hanimface eval`
# (cli/cmd_eval.cpp, eval_methods) on ICT-FaceKit (LOE 1, 2, 3), the embedded procedural head
# (LOE 1, 2, 3) and the Web3D Jin LOE 1 action units, each on the splits "combos" (unseen random
# combinations of the shapes) and "leave-out:mouth" (trained without any mouth or jaw shape).
# Regions: expansion from the shipped feature points (eval --partition expand). Seed 1.
#
# Usage: bench/eval.sh [BUILD_DIR]   (default: build; needs the hanimface executable built there)
# Writes docs/eval.json, the part of docs/eval.md below its results marker, and the heatmaps
# docs/images/eval-*.png. Data that is absent (../shared/data) is skipped with a message.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
cli="$build/hanimface"
[ -x "$cli" ] || { echo "eval.sh: $cli not found: build first (scripts/build.sh $build)" >&2; exit 2; }
data="$here/../shared/data"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$here"

runs=()
run() {  # run NAME ARGS...: one evaluation into $tmp/NAME.json and .md
  local name=$1
  shift
  echo "== $name" >&2
  local t0=$SECONDS
  "$cli" eval "$@" -o "$tmp/$name.json" --md "$tmp/$name.md" >/dev/null
  echo "   $((SECONDS - t0)) s" >&2
  runs+=("$name")
}

start=$SECONDS
splits=(combos leave-out:mouth)
ict="$data/ict-facekit/FaceXModel"
if [ -d "$ict" ]; then
  for loe in 1 2 3; do
    for split in "${splits[@]}"; do
      extra=()
      if [ "$loe" = 3 ] && [ "$split" = leave-out:mouth ]; then
        extra=(--heatmap "$tmp/heatmaps" --heatmap-rows "no motion,ridge,rbf-biharmonic")
      fi
      run "ict-loe$loe-${split/:/-}" --anim "$ict" --points "data/landmarks/ict-facekit-loe$loe.json" --split "$split" \
        --dataset "ICT-FaceKit LOE $loe" "${extra[@]}"
    done
  done
else
  echo "eval.sh: $ict not found: ICT-FaceKit skipped" >&2
fi

"$cli" demo --out "$tmp/demo" >/dev/null
for loe in 1 2 3; do
  for split in "${splits[@]}"; do
    run "head-loe$loe-${split/:/-}" --anim "$tmp/demo/expressions" --points "data/landmarks/procedural-head-loe$loe.json" \
      --split "$split" --dataset "procedural head LOE $loe"
  done
done

jin="$data/web3d-jin-loe1"
if [ -d "$jin" ]; then
  for split in "${splits[@]}"; do
    run "jin-loe1-${split/:/-}" --anim "$jin" --points data/landmarks/jin-loe1.json --split "$split" \
      --dataset "Jin LOE 1 action units"
  done
else
  echo "eval.sh: $jin not found: Jin skipped" >&2
fi
elapsed=$((SECONDS - start))

command="bench/eval.sh ${1:-build}"
commit=$(git -C "$here" rev-parse --short HEAD 2>/dev/null || echo unknown)
{
  printf '{\n  "command": "%s",\n  "commit": "%s",\n  "seconds": %d,\n  "runs": [\n' "$command" "$commit" "$elapsed"
  sep=""
  for r in "${runs[@]}"; do
    printf '%s' "$sep"
    sed 's/^/    /' "$tmp/$r.json"
    sep=","
  done
  printf '  ]\n}\n'
} >"$tmp/eval.json"
mv "$tmp/eval.json" docs/eval.json

marker='<!-- results: everything below is written by bench/eval.sh -->'
[ -f docs/eval.md ] || printf '# Evaluation\n\n%s\n' "$marker" >docs/eval.md
grep -qF "$marker" docs/eval.md || printf '\n%s\n' "$marker" >>docs/eval.md
{
  sed "/^$(printf '%s' "$marker" | sed 's/[][\/.*^$]/\\&/g')\$/q" docs/eval.md
  echo
  echo "Made by \`$command\` at commit $commit ($(nproc) cores, ${elapsed} s in all); every figure is"
  echo "in docs/eval.json."
  echo
  if command -v jq >/dev/null; then
    echo "## Summary: RMSE over the moving vertices (mesh units; ICT and the head in cm; 4 significant digits)"
    echo
    jq -r '.runs as $r | ($r[0].rows | map(.method)) as $m |
      "| data | split | " + ($m | join(" | ")) + " |",
      "|---|---|" + ($m | map("---|") | join("")),
      ($r[] | "| \(.dataset) | \(.split) | " + (.rows | map(if .failure then "failed" else (.moving_rmse | if . == 0 then "0" else (pow(10; 3 - (fabs | log10 | floor))) as $s | (. * $s | round / $s | tostring) end) end) | join(" | ")) + " |")' \
      docs/eval.json
    echo
  fi
  echo "## Tables"
  echo
  for r in "${runs[@]}"; do cat "$tmp/$r.md"; done
  if [ -d "$tmp/heatmaps" ]; then
    echo "## Heatmaps: ICT-FaceKit LOE 3, leave-out:mouth"
    echo
    echo "One colour range for all pictures: 0 to the largest 99th percentile of the rows' per-vertex RMS errors"
    echo "(vertices above it show the top colour)."
    echo
    for f in "$tmp"/heatmaps/*.png; do
      name="eval-$(basename "$f")"
      cp "$f" "docs/images/$name"
      echo "![$(basename "$f" .png)](images/$name)"
    done
    echo
  fi
} >"$tmp/eval.md"
mv "$tmp/eval.md" docs/eval.md
echo "wrote docs/eval.json and docs/eval.md in ${elapsed} s" >&2
