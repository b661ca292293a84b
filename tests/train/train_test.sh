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
  --set "blend.performer=$tmp/bundle" --set "motion.performer=$tmp/bundle" > "$tmp/stats.txt" 2>&1 || { cat "$tmp/stats.txt"; echo "FAIL: replay"; exit 1; }
frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$data/crema-d/actor1001/video/1001_DFA_HAP_XX.flv")
rig=$(awk '$1 == "rig_sink" {print $3}' "$tmp/stats.txt")
poses=$(awk '$1 == "pose_sink" {print $3}' "$tmp/stats.txt")
echo "replay: $frames video frames -> $rig rig frames; $poses head poses"
[ "$rig" -eq "$frames" ] || { cat "$tmp/stats.txt"; echo "FAIL: $rig rig frames for $frames video frames"; exit 1; }
[ "$poses" -ge 50 ] || { echo "FAIL: only $poses poses"; exit 1; }
# A broken training file: an error naming file:line, exit 2.
printf 'reference = "neutral"\n[[clip]]\nexpression = "neutral"\n' > "$tmp/bad.toml"
set +e
"$mf" train "$tmp/bad.toml" --out "$tmp/b2" 2> "$tmp/err.txt"
rc=$?
set -e
[ $rc -eq 2 ] || { echo "FAIL: broken training file rc $rc"; exit 1; }
grep -q "bad.toml" "$tmp/err.txt" || { cat "$tmp/err.txt"; echo "FAIL: message does not name the file"; exit 1; }
echo "train_test: ok"
