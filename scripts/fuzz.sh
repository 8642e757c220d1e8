#!/usr/bin/env bash
# Replay and fuzz the readers with libFuzzer under AddressSanitizer + UndefinedBehaviorSanitizer
# (tests/fuzz, docs/fuzzing.md). Builds the clang build if needed (the one scripts/test.sh uses for
# the sanitizer tests), writes the seed corpora, replays seeds and tests/fuzz/regressions, then
# fuzzes each target for the given time, one after the other, and prints the executions per target.
# Usage: scripts/fuzz.sh [--build DIR] [--time SECONDS] [--jobs N] [--replay-only] [TARGET...]
#   --jobs N fuzzes N targets at a time (default 1; each target is one process on one core).
#   TARGET: obj ply pc2 weights_csv rhubarb tracks_csv points_json labels_json values_text gltf glb x3d shape_matches
#           hfm hfm_payload (default: all). New corpus entries stay in DIR/fuzz-corpus/<target>;
#           a finding is written to DIR/fuzz-findings/ and makes the script exit 1.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build="$here/build-sanitize"
seconds=60
replay_only=0
jobs=1
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$(realpath -m "$2"); shift 2 ;;
    --time) seconds=$2; shift 2 ;;
    --replay-only) replay_only=1; shift ;;
    --jobs) jobs=$2; shift 2 ;;
    -h|--help) sed -n 2,11p "$0"; exit 0 ;;
    -*) echo "fuzz: unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
all=(obj ply pc2 weights_csv rhubarb tracks_csv points_json labels_json values_text gltf glb x3d hfm hfm_payload landmarks_csv landmark_map calibration shape_matches)
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")

if ! command -v clang++ >/dev/null 2>&1; then
  echo "fuzz: clang++ not found (scripts/install-deps.sh installs it)" >&2
  exit 2
fi
if [ ! -f "$build/CMakeCache.txt" ] || ! grep -q "HANIMFACE_FUZZ:BOOL=ON" "$build/CMakeCache.txt"; then
  bash "$here/scripts/build.sh" "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DHANIMFACE_SANITIZE=ON -DHANIMFACE_FUZZ=ON -DHANIMFACE_BUILD_BENCH=OFF -DHANIMFACE_NATIVE=OFF
else
  cmake --build "$build" -j "${HANIMFACE_JOBS:-$(nproc)}" --target hanimface_fuzz_seeds \
    $(printf 'fuzz_%s ' "${targets[@]}") >/dev/null
fi

seeds="$build/fuzz-seeds"
rm -rf "$seeds"
"$build/hanimface_fuzz_seeds" "$seeds"
findings="$build/fuzz-findings"
mkdir -p "$findings"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
# Limits: 3 GB of resident memory, 2 GB in one allocation, 10 s for one input.
limits=(-rss_limit_mb=3072 -malloc_limit_mb=2048 -timeout=10)
# One target: replay, then fuzz; its outcome goes to $findings/$t.result (first word ok or failed)
# so that targets can run side by side.
run_target() {
  local t=$1
  local bin="$build/fuzz_$t"
  local regress="$here/tests/fuzz/regressions/$t"
  local dirs=("$seeds/$t")
  [ -d "$regress" ] && dirs+=("$regress")
  local log="$findings/$t.log" result="$findings/$t.result"
  # Replay: every seed and every input that ever failed, once, at full length.
  if ! "$bin" "${limits[@]}" -runs=0 -artifact_prefix="$findings/$t-" "${dirs[@]}" >"$log" 2>&1; then
    echo "fuzz: $t: replaying the corpus failed (see $log)"
    echo "failed" >"$result"
    return
  fi
  local inputs
  inputs=$(find "${dirs[@]}" -type f | wc -l)
  if [ "$replay_only" = 1 ]; then
    echo "ok $t: replayed $inputs inputs" >"$result"
    return
  fi
  local corpus="$build/fuzz-corpus/$t"
  mkdir -p "$corpus"
  if "$bin" "${limits[@]}" -max_len=20000 -max_total_time="$seconds" -print_final_stats=1 \
      -artifact_prefix="$findings/$t-" "$corpus" "${dirs[@]}" >"$log" 2>&1; then
    local execs
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    echo "ok $t: replayed $inputs inputs, then ${execs:-?} executions in ${seconds} s, no finding" >"$result"
  else
    echo "fuzz: $t: FINDING (log $log, input $(ls -t "$findings/$t-"* 2>/dev/null | head -1))"
    tail -n 30 "$log" | sed 's/^/  /'
    echo "failed" >"$result"
  fi
}
for t in "${targets[@]}"; do rm -f "$findings/$t.result"; done
running=0
for t in "${targets[@]}"; do
  if [ "$running" -ge "$jobs" ]; then wait -n || true; running=$((running - 1)); fi
  run_target "$t" &
  running=$((running + 1))
done
wait || true
failed=()
summary=()
for t in "${targets[@]}"; do
  r=$(cat "$findings/$t.result" 2>/dev/null || echo failed)
  if [ "${r%% *}" = ok ]; then summary+=("${r#ok }"); else failed+=("$t"); fi
done
[ ${#summary[@]} -eq 0 ] || printf '%s\n' "${summary[@]}"
[ ${#failed[@]} -eq 0 ] || echo "fuzz: failed targets: ${failed[*]}"
echo "fuzz: $(( ${#targets[@]} - ${#failed[@]} )) passed, ${#failed[@]} failed"
[ ${#failed[@]} -eq 0 ]
