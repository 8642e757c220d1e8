#!/usr/bin/env bash
# Mutation check: applies each mutant of scripts/mutants.txt on its own to a detached worktree of
# HEAD, rebuilds (Release), runs the whole ctest, and reports which tests failed. A mutant that no
# test notices, or only one, is a behaviour the tests do not guard. Each mutant is a rebuild and a
# full test run (about 10-20 minutes on 2 cores), so this is not part of CI: run it after changing
# a guarded behaviour or its tests (docs/testing.md).
#   bash scripts/mutate.sh [--check] [--out REPORT.md] [--tests REGEX] [--in-place BUILD] [NAME...]
#   --check     only verify that every mutant applies (its `old` text occurs exactly once)
#   --tests     run only the ctest tests matching REGEX (ctest -R): quicker, and the report says so
#   --in-place  mutate this checkout and rebuild BUILD (an existing build folder of it) instead
#               of a fresh worktree; each mutated file must be unmodified, and is restored
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
list=$here/scripts/mutants.txt
out=$here/build-mutate/report.md
check=0
tests=
inplace=
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    --check) check=1; shift ;;
    --out) out=$(realpath -m "$2"); shift 2 ;;
    --tests) tests=$2; shift 2 ;;
    --in-place) inplace=$(realpath -m "$2"); shift 2 ;;
    -h|--help) sed -n 2,12p "$0"; exit 0 ;;
    -*) echo "mutate: unknown option $1" >&2; exit 2 ;;
    *) names+=("$1"); shift ;;
  esac
done

# apply.py LIST NAME ROOT: applies one mutant in ROOT; with NAME "--check" checks them all.
apply() {
  python3 - "$list" "$1" "$2" <<'PY'
import sys, re, pathlib
lst, want, root = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
mutants, cur = [], None
for n, line in enumerate(open(lst, encoding="utf-8"), 1):
    line = line.rstrip("\n")
    if not line.strip() or line.startswith("#"):
        continue
    m = re.match(r"\[([\w-]+)\] (.*)", line)
    if m:
        cur = {"name": m.group(1), "what": m.group(2), "line": n}
        mutants.append(cur)
        continue
    key, _, text = line.partition(" ")
    if cur is None or key not in ("file", "old", "new"):
        sys.exit(f"{lst}:{n}: expected [name], file, old or new")
    cur[key] = text.replace("\\n", "\n")
bad = 0
for m in mutants:
    if want not in ("--check", "--list", m["name"]):
        continue
    if want == "--list":
        print(m["name"])
        continue
    missing = [k for k in ("file", "old", "new") if k not in m]
    if missing:
        sys.exit(f"{lst}:{m['line']}: mutant {m['name']} lacks {', '.join(missing)}")
    p = root / m["file"]
    text = p.read_text(encoding="utf-8")
    count = text.count(m["old"])
    if count != 1:
        print(f"{m['name']}: its old text occurs {count} times in {m['file']}", file=sys.stderr)
        bad += 1
        continue
    if want == "--check":
        print(f"{m['name']}: applies ({m['what']})")
    else:
        p.write_text(text.replace(m["old"], m["new"]), encoding="utf-8")
        print(m["what"])
sys.exit(1 if bad else 0)
PY
}

if [ $check = 1 ]; then
  apply --check "$here"
  exit $?
fi
[ ${#names[@]} -gt 0 ] || mapfile -t names < <(apply --list "$here")

work=$here/build-mutate
mkdir -p "$work"
jobs=${HANIMFACE_JOBS:-$(nproc)}
if [ -n "$inplace" ]; then
  tree=$here
  build=$inplace
  [ -f "$build/CMakeCache.txt" ] || { echo "mutate: $build is not a build folder" >&2; exit 2; }
  if ! git -C "$here" diff --quiet -- src; then
    echo "mutate: --in-place needs src/ unmodified (commit or stash first)" >&2
    exit 2
  fi
  trap 'git -C "$here" checkout -q -- src' EXIT
else
  tree=$work/tree
  build=$work/build
  git -C "$here" worktree remove --force "$tree" >/dev/null 2>&1 || true
  git -C "$here" worktree add --detach "$tree" HEAD >/dev/null
  trap 'git -C "$here" worktree remove --force "$tree" >/dev/null 2>&1 || true' EXIT
  cmake -S "$tree" -B "$build" -DCMAKE_BUILD_TYPE=Release -DHANIMFACE_NATIVE=OFF >/dev/null
fi
ctest_args=(-j "$jobs" --timeout 1800)
[ -z "$tests" ] || ctest_args+=(-R "$tests")

{
  echo "# Mutation check of $(git -C "$here" rev-parse --short HEAD)"
  echo
  if [ -n "$tests" ]; then echo "Only the tests matching \`$tests\` were run."; else echo "The whole ctest was run."; fi
  echo
  echo "| mutant | what it breaks | tests that failed |"
  echo "|---|---|---|"
} >"$out.tmp"
for name in "${names[@]}"; do
  git -C "$tree" checkout -q -- src
  what=$(apply "$name" "$tree")
  echo "mutate: $name: $what" >&2
  if ! cmake --build "$build" -j "$jobs" >"$work/$name.build.log" 2>&1; then
    failed="(does not build: $work/$name.build.log)"
  else
    (cd "$build" && ctest "${ctest_args[@]}" >"$work/$name.ctest.log" 2>&1) || true
    # Only the list under "The following tests FAILED:" (not the disabled tests' list).
    failing=$(sed -n '/^The following tests FAILED:/,/^$/s/^[[:space:]]*[0-9]\+ - \([^ ]*\) .*/\1/p' "$work/$name.ctest.log")
    failed=$(printf '%s\n' "$failing" | sed '/^$/d' | paste -sd, - | sed 's/,/, /g')
    n=$(printf '%s\n' "$failing" | sed '/^$/d' | wc -l)
    failed="$n: ${failed:-none}"
  fi
  echo "| \`$name\` | $what | $failed |" >>"$out.tmp"
  echo "mutate: $name: $failed" >&2
done
git -C "$tree" checkout -q -- src
if [ -n "$inplace" ]; then cmake --build "$build" -j "$jobs" >/dev/null 2>&1 || true; fi
mv "$out.tmp" "$out"
echo "wrote $out"
