#!/usr/bin/env bash
# The head-motion database at 2 min, 20 min and 2 h (bench/headmotion_scale_bench.cpp): build time, memory, and the
# per-segment matching and decoding cost, k-d tree against scan. One core. Needs ../shared/data.
# Writes bench/results/headmotion_scale.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_headmotion_scale
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_headmotion_scale > /dev/null; }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results/headmotion_scale.md
