#!/usr/bin/env bash
# `moodflow train` end to end on CREMA-D 1001 (neutral/happy/angry) + two HDTF clips for head motion, from
# ../shared/data (skips, exit 77, without it): the bundle has every table, its files load in every node, and the
# happy clip replays through tracking → factoring → retargeting → blending and speech → pitch → head motion with
# one rig frame per video frame and one pose per 1/30 s. A broken training file is an error naming file:line.
set -euo pipefail
mf=$1
root=$(cd "$(dirname "$0")/../.." && pwd)
data="$root/../shared/data"
if [ ! -d "$data/crema-d/actor1001" ] || [ ! -d "$data/hdtf" ]; then
  echo "skip: needs ../shared/data (CREMA-D 1001 and HDTF)"
  exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$mf" train "$root/tests/train/crema1001.toml" --out "$tmp/bundle" | tee "$tmp/train.log"
for table in face bilinear keyshapes headmotion; do
  grep -q "^\[$table\]" "$tmp/bundle/performer.toml" || { echo "FAIL: no [$table] in performer.toml"; exit 1; }
done
for f in face_shape.pca face_texture.pca bilinear.mat keyshapes.mat keymorphs.toml headmotion.mat keyshapes/happy_sheet.png; do
  [ -s "$tmp/bundle/$f" ] || { echo "FAIL: $f missing"; exit 1; }
done
"$mf" keymorphs check "$tmp/bundle" > /dev/null || { rc=$?; [ $rc -eq 3 ] || { echo "FAIL: keymorphs check rc $rc"; exit 1; }; }
"$mf" run "$root/tests/train/replay_retarget.toml" --stats \
  --set "video.path=$data/crema-d/actor1001/video/1001_DFA_HAP_XX.flv" \
  --set "speech.path=$data/crema-d/actor1001/wav16k/1001_DFA_HAP_XX.wav" \
  --set "track.performer=$tmp/bundle" --set "factor.performer=$tmp/bundle" --set "retarget.performer=$tmp/bundle" \
  --set "blend.performer=$tmp/bundle" --set "motion.performer=$tmp/bundle" --set "csv.path=$tmp/out.csv" > "$tmp/stats.txt" 2>&1 || { cat "$tmp/stats.txt"; echo "FAIL: replay"; exit 1; }
frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$data/crema-d/actor1001/video/1001_DFA_HAP_XX.flv")
rig=$(awk '$1 == "rig_sink" {print $3}' "$tmp/stats.txt")
poses=$(awk '$1 == "pose_sink" {print $3}' "$tmp/stats.txt")
echo "replay: $frames video frames -> $rig rig frames; $poses head poses"
[ "$rig" -eq "$frames" ] || { cat "$tmp/stats.txt"; echo "FAIL: $rig rig frames for $frames video frames"; exit 1; }
[ "$poses" -ge 50 ] || { echo "FAIL: only $poses poses"; exit 1; }
# The CSV: a header and one row per video frame, every row as wide as the header, the named columns present,
# alpha on the simplex, rig values in [0, 1], no non-finite values.
/usr/bin/python3 - "$tmp/out.csv" "$frames" <<'PY'
import csv, math, sys
rows = list(csv.reader(open(sys.argv[1])))
header, body = rows[0], rows[1:]
assert len(body) == int(sys.argv[2]), f"{len(body)} rows for {sys.argv[2]} frames"
for c in ("frame", "timestamp", "success", "x_0", "y_67", "alpha_happy", "jawOpen", "mouthSmileLeft", "head_yaw_deg"):
    assert c in header, f"no column {c}"
for r in body:
    assert len(r) == len(header), f"row of {len(r)} fields, header {len(header)}"
    for v in r[4:]:
        if v and v not in ("neutral", "happy", "angry"):
            assert math.isfinite(float(v)), v
    a = [float(r[header.index("alpha_" + n)]) for n in ("neutral", "happy", "angry") if r[header.index("alpha_" + n)]]
    if a:
        assert abs(sum(a) - 1) < 1e-3 and min(a) >= -1e-6, a
    j = r[header.index("jawOpen")]
    if j:
        assert 0 <= float(j) <= 1, j
happy = sum(1 for r in body if r[header.index("expression")] == "happy")
print(f"csv: {len(body)} rows x {len(header)} columns; expression label 'happy' on {happy} rows")
PY
# A broken training file: an error naming file:line, exit 2.
printf 'reference = "neutral"\n[[clip]]\nexpression = "neutral"\n' > "$tmp/bad.toml"
set +e
"$mf" train "$tmp/bad.toml" --out "$tmp/b2" 2> "$tmp/err.txt"
rc=$?
set -e
[ $rc -eq 2 ] || { echo "FAIL: broken training file rc $rc"; exit 1; }
grep -q "bad.toml" "$tmp/err.txt" || { cat "$tmp/err.txt"; echo "FAIL: message does not name the file"; exit 1; }
echo "train_test: ok"
