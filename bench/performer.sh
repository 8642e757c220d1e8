#!/usr/bin/env bash
# Another face drives ICT-FaceKit: the identity test of docs/tracking.md ("A performer who is not
# the mesh"). A performance of the embedded procedural head (track-eval's, 40 frames, seed 1,
# head swing 3 degrees) is rendered, preceded by its rest render as frame 0; MediaPipe tracks it;
# the landmarks drive an ICT-FaceKit LOE 3 model through ICT's own landmark map, with the
# displacements measured from the map's rest (ICT's render), from frame 0 (the performer's
# neutral) and from the sequence's typical frame. Per reference it prints the decoded skin's RMS
# distance from ICT's rest (frame 0, median, max; head frame) and, over frames 1-40, the Pearson
# correlation of four distances on the decoded ICT with the same distances on the procedural
# head's true feature points: chin drop (glabella to mental protuberance), inner-lip gap, mouth
# width (the oral commissures), left eye opening (pretarsal eyelids).
#
# Usage: bench/performer.sh [BUILD_DIR]   (needs the tracker's npm packages, ../shared/data and numpy)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
cli="$build/hanimface"
[ -x "$cli" ] || { echo "performer.sh: $cli not found: build first (scripts/build.sh $build)" >&2; exit 2; }
ict="$here/../shared/data/ict-facekit/FaceXModel"
[ -d "$ict" ] || { echo "performer.sh: $ict not found" >&2; exit 2; }
points="$here/data/landmarks/ict-facekit-loe3.json"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

"$cli" demo --out "$tmp/demo" >/dev/null
"$cli" track-eval --anim "$tmp/demo/expressions" --points "$here/data/landmarks/procedural-head-loe3.json" --frames 40 \
  --calibration 0 --head-degrees 3 --keep -o "$tmp/te" >/dev/null
mkdir "$tmp/perf"
cp "$tmp/te/work/rest.png" "$tmp/perf/frame_0000.png"
for i in $(seq 0 39); do cp "$tmp/te/work/frames/$(printf frame_%04d.png "$i")" "$tmp/perf/$(printf frame_%04d.png $((i + 1)))"; done
"$cli" track "$tmp/perf" -o "$tmp/perf.csv" >/dev/null
"$cli" landmark-map "$ict/generic_neutral_mesh.obj" --points "$points" -o "$tmp/map.json" >/dev/null
"$cli" partition "$ict/generic_neutral_mesh.obj" --points "$points" -o "$tmp/labels.json" >/dev/null
"$cli" encode --mesh "$ict/generic_neutral_mesh.obj" --anim "$ict" --points "$points" --labels "$tmp/labels.json" \
  -o "$tmp/ict.hfm" >/dev/null
for n in rest 0 typical; do
  "$cli" landmark-tracks "$tmp/perf.csv" --map "$tmp/map.json" --mesh "$ict/generic_neutral_mesh.obj" --neutral-frame "$n" \
    -o "$tmp/tracks_$n.csv" >"$tmp/tracks_$n.log"
done
sed -n 's/^displacements measured from frame \([0-9]*\).*/the typical frame: \1/p' "$tmp/tracks_typical.log"

# Debian's python3 (numpy is a Debian package here), also where another python3 comes first on PATH.
py=/usr/bin/python3
[ -x "$py" ] || py=python3
"$py" - "$cli" "$tmp" "$ict/generic_neutral_mesh.obj" "$points" <<'PY'
import csv, json, struct, subprocess, sys
import numpy as np

cli, tmp, neutral, points = sys.argv[1:5]

def quat(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

def head_frame(src, dst):
    """The tracks with their head pose undone (positions = R x + t), written without the pose."""
    rows = list(csv.reader(open(src)))
    n = rows[0].index("rigid_qw")
    out = [rows[0][:n]]
    for r in rows[1:]:
        v = [float(x) for x in r]
        P = np.array(v[1:n]).reshape(-1, 3)
        H = (P - np.array(v[n + 4:n + 7])) @ quat(*v[n:n + 4])
        out.append([r[0]] + ["%.7g" % x for x in H.ravel()])
    csv.writer(open(dst, "w")).writerows(out)

def read_pc2(path):
    b = open(path, "rb").read()
    n, = struct.unpack("<i", b[16:20])
    f, = struct.unpack("<i", b[28:32])
    return np.frombuffer(b[32:], dtype="<f4").reshape(f, n, 3)

rest = np.array([[float(x) for x in l.split()[1:4]] for l in open(neutral) if l.startswith("v ")])
skin = np.arange(9409)  # ICT-FaceKit's face and skin part: its first 9,409 vertices
vertex = {p["region"]: p["vertex"] for p in json.load(open(points))["points"]}
rows = list(csv.reader(open(f"{tmp}/te/work/true_tracks.csv")))
truth = np.array([[float(x) for x in r] for r in rows[1:]])
def true_point(name):
    i = rows[0].index(name + "_x")
    return truth[:, i:i + 3]
distances = {"chin drop": ("Glabella", "Mental_protuberance"),
             "inner-lip gap": ("Mid_upper_labial_mucosa", "Center_lower_labial_mucosa"),
             "mouth width": ("Left_oral_commissure", "Right_oral_commissure"),
             "eye opening": ("Left_upper_pretarsal_eyelid", "Left_lower_pretarsal_eyelid")}
print("| measured from | skin RMS from ICT's rest, frame 0 (cm) | median | max | "
      + " | ".join(f"{k} r" for k in distances) + " |")
print("|---" * (4 + len(distances)) + "|")
for n, label in (("rest", "the map's rest (ICT's render)"), ("0", "frame 0 (the performer's neutral)"),
                 ("typical", "the typical frame")):
    head_frame(f"{tmp}/tracks_{n}.csv", f"{tmp}/head_{n}.csv")
    subprocess.run([cli, "decode", f"{tmp}/ict.hfm", "--tracks", f"{tmp}/head_{n}.csv", "-o", f"{tmp}/d_{n}.pc2"],
                   check=True, capture_output=True)
    A = read_pc2(f"{tmp}/d_{n}.pc2")
    d = np.sqrt(((A[:, skin] - rest[skin]) ** 2).sum(-1).mean(-1))
    r = []
    for a, b in distances.values():
        t = np.linalg.norm(true_point(a) - true_point(b), axis=1)
        e = np.linalg.norm(A[1:, vertex[a]] - A[1:, vertex[b]], axis=1)
        r.append("%.2f" % np.corrcoef(t, e)[0, 1])
    print(f"| {label} | {d[0]:.3f} | {np.median(d):.3f} | {d.max():.3f} | " + " | ".join(r) + " |")
PY
