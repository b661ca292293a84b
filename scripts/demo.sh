#!/usr/bin/env bash
# Sets up a fresh machine (system packages, as root), builds moodflow and runs the bundled demo, leaving its outputs
# in out/demo/: a performer trained from three shipped CREMA-D takes (neutral, happy, angry; ODbL) with its training
# report, a clip replayed through it (tracking → expression factoring → retargeting onto ARKit, head motion from its
# speech) into a CSV, a glTF animation, a BVH and a preview MP4, the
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
# 2. Train the performer: the three takes, with a head-motion database from their own speech and tracked head pose.
bash scripts/train-performer.sh "$mf" "$out" neutral="$fx/crema1001_neu.mp4" happy="$fx/crema1001_hap.mp4" angry="$fx/crema1001_ang.mp4"
# 3. Replay the happy take through the performer, and re-render the neutral take halfway happy.
p="$out/performer"
$mf run graphs/replay_file.toml --arg "video=$fx/crema1001_hap.mp4" --arg "speech=$out/clips/happy.wav" \
  --arg "performer=$p" --arg "out=$out" --stats > "$out/replay_stats.txt" 2>&1
if [ -d tools/gltf-validator/node_modules/gltf-validator ]; then node tools/gltf-validator/validate.mjs "$out/replay.glb"; fi
$mf run graphs/expression_shader.toml --set "video.path=$fx/crema1001_neu.mp4" --arg "performer=$p" \
  --set "rec.dir=$out/halfway_happy" > /dev/null
echo
echo "demo outputs in $(pwd)/$out:"
echo "  performer/              the trained bundle: performer.toml, models, keyshapes/*_sheet.png, keymorphs.toml"
echo "  performer/report/index.html  the training report (tracking, PCA, bilinear fit, expressions, keyshapes, head motion)"
echo "  replay.csv              the happy take, one row per frame: landmarks, pose, alpha, ARKit channels, head motion"
echo "  replay.glb              its animation on the generated reference head (glTF 2.0: morph weights + head rotation)"
echo "  replay_head.bvh         the head motion synthesised from its speech (BVH)"
echo "  replay_preview.mp4      the preview: input with landmarks, the driven face, alpha and channel bars"
echo "  halfway_happy/video.mkv the neutral take re-rendered halfway happy (paper Fig. 2)"
echo "  trace.json              the engine demo's Chrome trace (https://ui.perfetto.dev)"
echo
echo "see the animation on the avatar, with its speech, in the browser:"
echo "  $mf view $out/replay.glb --audio $out/clips/happy.wav"
