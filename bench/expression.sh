#!/usr/bin/env bash
# The expression model on real clips (bench/expression_bench.cpp): per-clip recognition and jitter (prior off/on)
# on CREMA-D 1001 and MEAD M030, per-frame factoring and shader cost (one core), and the Fig. 2 image.
# Needs ../shared/data. Writes bench/results/expression.md and bench/results/expression_shader.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_expression
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_expression > /dev/null; }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results
