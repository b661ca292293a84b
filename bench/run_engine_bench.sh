#!/usr/bin/env bash
# The engine benchmark, side by side in one run: moodflow, oneTBB flow::graph and GStreamer on chains of
# 1, 4 and 16 passthrough stages (inline hop cost, cross-thread hop latency at a paced 1 kHz, burst
# throughput), plus moodflow's steady-state allocations per packet and the cost of its always-on
# statistics, and moodflow without run-to-completion (its old scheduling, every worker hop through a queue). Each figure is the median of 3 runs (9 for the inline hop), systems interleaved. Writes bench/results/engine.md.
# Usage: bench/run_engine_bench.sh [--quick]   (run as root the first time: it installs the peers)
set -euo pipefail
cd "$(dirname "$0")/.."
reps=3
[ "${1:-}" = "--quick" ] && reps=1
bash bench/install-peers.sh > /dev/null
cmake --preset release -DMOODFLOW_BUILD_BENCH=ON > /dev/null
cmake --build --preset release -j "$(nproc)" --target bench_engine bench_peer_tbb bench_peer_gst bench_micro > /dev/null
b=build/release/bench
out=bench/results/engine.jsonl
: > "$out"
# The inline runs are single-threaded: every system's on the same core, since the two vCPUs of a VM can differ in
# speed by a third (seen here). The threaded runs are not pinned.
for mode in inline hop burst; do
  pin=()
  [ "$mode" = inline ] && command -v taskset > /dev/null && pin=(taskset -c 0)
  n=$reps
  [ "$mode" = inline ] && n=$((reps * 3))  # short runs, on a VM whose speed moves from minute to minute: more of them
  for chain in 1 4 16; do
    for r in $(seq "$n"); do
      "${pin[@]}" "$b/bench_engine" --mode "$mode" --chain "$chain" >> "$out"
      "${pin[@]}" "$b/peers/bench_peer_tbb" --mode "$mode" --chain "$chain" >> "$out"
      "${pin[@]}" "$b/peers/bench_peer_gst" --mode "$mode" --chain "$chain" >> "$out"
      [ "$mode" = inline ] || "$b/bench_engine" --mode "$mode" --chain "$chain" --run-to-completion 0 >> "$out"
    done
  done
done
for chain in 4 16; do "$b/bench_engine" --mode allocs --chain "$chain" >> "$out"; done
"$b/bench_engine" --mode allocs --chain 16 --run-to-completion 0 >> "$out"
"$b/bench_engine" --mode stats --chain 4 >> "$out"
python3 bench/summarize_engine.py "$out" "$(nproc)" > bench/results/engine.md
cat bench/results/engine.md
