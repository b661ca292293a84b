#!/usr/bin/env bash
# Retargeting (bench/retarget_bench.cpp): incremental vs cold NNLS vs SciPy on identical real problems (with a moodflow
# figure from (A, y) that does the same work as one SciPy call; the output says what each clock includes), and the
# whole retarget + blend per frame, one core. Needs ../shared/data. Writes bench/results/retarget.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_retarget
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_retarget > /dev/null; }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results
