#!/usr/bin/env bash
# Sets up a fresh machine (system packages, as root), builds moodflow and runs the bundled demo, leaving its outputs
# in out/demo/: a performer trained from three shipped CREMA-D takes (neutral, happy, angry; ODbL), a clip replayed
# through it (tracking → expression factoring → retargeting onto ARKit, head motion from its speech) into a CSV, the
# same clip re-rendered halfway happy (paper Fig. 2), and the engine's own demo with a trace.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/setup-tools.sh
cmake --preset release -DMOODFLOW_BUILD_TESTS=OFF -DMOODFLOW_BUILD_BENCH=OFF > /dev/null
cmake --build --preset release -j "$(nproc)"
out=out/demo
rm -rf "$out"
mkdir -p "$out/clips"
mf=./build/release/apps/moodflow
fx=tests/fixtures/performer
# 1. The engine: synthetic streams through a simulated pipeline, traced.
$mf run graphs/engine_demo.toml --stats --trace "$out/trace.json" > "$out/engine_stats.txt"
# 2. Speech and tracked head pose of each take, for the head-motion database (the pose from our own tracker).
for e in neu hap ang; do
  ffmpeg -v error -y -i "$fx/crema1001_$e.mp4" -vn -ac 1 -ar 16000 "$out/clips/$e.wav"
  $mf run graphs/track_pose.toml --set "video.path=$fx/crema1001_$e.mp4" --set "csv.path=$out/clips/${e}_track.csv" > /dev/null
  awk -F, 'NR == 1 { print "frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz"; next }
           $4 == 1 { print $1 "," $2 "," $8 "," $9 "," $10 "," $5 "," $6 "," $7 }' "$out/clips/${e}_track.csv" > "$out/clips/${e}_pose.csv"
done
# 3. Train the performer.
cat > "$out/training.toml" <<TOML
reference = "neutral"
[[clip]]
expression = "neutral"
video = "../../$fx/crema1001_neu.mp4"
audio = "clips/neu.wav"
[[clip]]
expression = "happy"
video = "../../$fx/crema1001_hap.mp4"
audio = "clips/hap.wav"
[[clip]]
expression = "angry"
video = "../../$fx/crema1001_ang.mp4"
audio = "clips/ang.wav"
[[headmotion]]
audio = "clips/neu.wav"
pose = "clips/neu_pose.csv"
[[headmotion]]
audio = "clips/hap.wav"
pose = "clips/hap_pose.csv"
[[headmotion]]
audio = "clips/ang.wav"
pose = "clips/ang_pose.csv"
TOML
$mf train "$out/training.toml" --out "$out/performer"
# 4. Replay the happy take through the performer, and re-render the neutral take halfway happy.
p="$out/performer"
$mf run graphs/replay_file.toml --set "video.path=$fx/crema1001_hap.mp4" --set "speech.path=$out/clips/hap.wav" \
  --set "track.performer=$p" --set "factor.performer=$p" --set "retarget.performer=$p" --set "blend.performer=$p" \
  --set "motion.performer=$p" --set "csv.path=$out/replay.csv" --stats > "$out/replay_stats.txt" 2>&1
$mf run graphs/expression_shader.toml --set "video.path=$fx/crema1001_neu.mp4" --set "track.performer=$p" \
  --set "shader.performer=$p" --set "rec.dir=$out/halfway_happy" > /dev/null
echo
echo "demo outputs in $(pwd)/$out:"
echo "  performer/              the trained bundle: performer.toml, models, keyshapes/*_sheet.png, keymorphs.toml"
echo "  replay.csv              the happy take, one row per frame: landmarks, pose, alpha, ARKit channels, head motion"
echo "  halfway_happy/video.mkv the neutral take re-rendered halfway happy (paper Fig. 2)"
echo "  trace.json              the engine demo's Chrome trace (https://ui.perfetto.dev)"
