#!/usr/bin/env bash
# Head-motion decoding cost per segment (bench/headmotion_bench.cpp) on HDTF, one core. Needs ../shared/data.
# Writes bench/results/headmotion.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_headmotion
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_headmotion > /dev/null; }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results/headmotion.md
