#!/usr/bin/env bash
# Retiming speed (bench/retime_bench.cpp): 60 s of real read speech (BEAT2's take in ../shared/data; no shipped
# fixture is long enough) aligned with a known time warp of itself, on one core. Writes bench/results/retime.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_retime
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_retime > /dev/null; }
speech=$(ls ../shared/data/beat2/*.flac 2>/dev/null | head -1 || true)
[ -n "$speech" ] || { echo "bench/retime.sh: needs ../shared/data/beat2 (60 s of speech)"; exit 77; }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results/retime.md "$speech" 60
