#!/usr/bin/env bash
# Sets up a fresh machine (system packages, as root), builds moodflow and runs the bundled demo, leaving
# its outputs in out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake --preset release -DMOODFLOW_BUILD_TESTS=OFF -DMOODFLOW_BUILD_BENCH=OFF > /dev/null
cmake --build --preset release -j "$(nproc)"
mkdir -p out/demo
mf=./build/release/apps/moodflow
# 1. The engine: synthetic camera + audio streams through a simulated pipeline, traced.
$mf run graphs/engine_demo.toml --stats --trace out/demo/trace.json
# 2. Media I/O: a real clip (CREMA-D, shipped) recorded losslessly, then replayed at its recorded pace
#    through an A/V skew probe.
$mf run graphs/transcode_record.toml --set rec.dir=out/demo/recording
$mf run graphs/replay_recording.toml --set session.dir=out/demo/recording --set mode=paced
echo
echo "demo outputs in $(pwd)/out/demo:"
echo "  frame_latency.csv  every frame's end-to-end latency"
echo "  trace.json         Chrome trace (open in https://ui.perfetto.dev or chrome://tracing)"
echo "  recording/         video.mkv (FFV1), audio.wav, timeline.csv of a real clip"
