#!/usr/bin/env bash
# Sets up a fresh machine (system packages, as root), builds moodflow and runs the bundled demo, leaving
# its outputs in out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake --preset release -DMOODFLOW_BUILD_TESTS=OFF -DMOODFLOW_BUILD_BENCH=OFF > /dev/null
cmake --build --preset release -j "$(nproc)"
mkdir -p out/demo
./build/release/apps/moodflow run graphs/engine_demo.toml --stats --trace out/demo/trace.json
echo
echo "demo outputs in $(pwd)/out/demo:"
echo "  frame_latency.csv  every frame's end-to-end latency"
echo "  trace.json         Chrome trace (open in https://ui.perfetto.dev or chrome://tracing)"
