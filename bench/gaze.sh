#!/usr/bin/env bash
# The per-frame cost of the pupils and the geometric channels (bench/gaze_bench.cpp) beside the landmark tracker's, on
# one core: CREMA-D actor 1001's six clips (480x360) and MEAD M030's eight (256x256) when ../shared/data is present,
# else the shipped CREMA-D fixture clips. Writes bench/results/gaze.md. (The issue's target: ≤ 0.3 ms per frame.)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_gaze
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_gaze > /dev/null; }
clips=(../shared/data/crema-d/actor1001/video/*.flv ../shared/data/mead/M030/video/*.mp4)
[ -f "${clips[0]}" ] || clips=(tests/fixtures/performer/*.mp4)
mkdir -p bench/results
{ echo "$(date -u +%F), $(nproc) cores ($(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1)); bench/gaze.sh"; echo
  taskset -c 0 "$bin" /dev/stdout "${clips[@]}" | sed -n '1,/^$/p;/^|/p' | awk '!seen[$0]++'; } > bench/results/gaze.md
cat bench/results/gaze.md
