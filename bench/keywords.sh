#!/usr/bin/env bash
# Keyword spotting on every shared recording with speech, against PocketSphinx's own full transcript
# (bench/keywords_bench.cpp). One core. Needs ../shared/data. Writes bench/results/keywords.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_keywords
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_keywords > /dev/null; }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results/keywords.md
