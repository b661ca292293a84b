#!/usr/bin/env bash
# Runs every libFuzzer target (fuzz/, built by the `fuzz` preset: clang, ASan + UBSan, LeakSanitizer) for RUNS
# executions each, starting from its seed corpus (fuzz/corpus/NAME, real files; for graph: graphs/ and
# tests/engine/bad_graphs/) plus what earlier runs found
# (build/fuzz/corpus/NAME). A crash, hang (> 10 s), leak, sanitizer report or allocation over 1 GB stops the target
# and leaves the input in build/fuzz/findings/NAME/: fix it, and keep the input in fuzz/regressions/NAME/ (CTest
# replays those on every build). Writes bench/results/fuzz.md. Needs clang and libclang-rt (Debian: clang,
# libclang-rt-14-dev). Usage: scripts/fuzz.sh [RUNS] [TARGET...]   (default 1000000, every target)
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-1000000}; shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(graph model_file bundle track_file vmc web_request)
cmake --preset fuzz > /dev/null || exit 1
cmake --build --preset fuzz -j "$(nproc)" --target "${targets[@]/%/_fuzzer}" > /dev/null || exit 1
status=0
rows=()
for t in "${targets[@]}"; do
  mkdir -p "build/fuzz/corpus/$t" "build/fuzz/findings/$t"
  start=$(date +%s)
  # The model-file readers' logic does not depend on matrix sizes, and big matrices only cost instrumented compares:
  # small inputs (the seeds are small valid files) keep it at thousands of runs per second.
  extra=()
  [ "$t" = model_file ] && extra=(-max_len=2048)
  seeds=("fuzz/corpus/$t")
  [ "$t" = graph ] && seeds=(graphs tests/engine/bad_graphs)  # read in place, as CTest's replay does
  "build/fuzz/fuzz/${t}_fuzzer" "${extra[@]}" -runs="$runs" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 \
    -artifact_prefix="build/fuzz/findings/$t/" "build/fuzz/corpus/$t" "${seeds[@]}" > "build/fuzz/$t.log" 2>&1
  rc=$?
  secs=$(( $(date +%s) - start ))
  execs=$(awk '/stat::number_of_executed_units/ { print $NF }' "build/fuzz/$t.log")
  rss=$(awk '/stat::peak_rss_mb/ { print $NF }' "build/fuzz/$t.log")
  units=$(find "build/fuzz/corpus/$t" -type f | wc -l)
  result="clean"
  if [ "$rc" != 0 ]; then
    result="**finding** ($(grep -m1 -oE 'ERROR: [A-Za-z]+: [a-z-]+|deadly signal|timeout|out-of-memory|leak' "build/fuzz/$t.log"); build/fuzz/findings/$t/)"
    status=1
  fi
  echo "| $t | ${execs:-?} | $secs | $(( ${execs:-0} / (secs > 0 ? secs : 1) )) | $units | ${rss:-?} | $result |" > "build/fuzz/$t.result"
  echo "$t: ${execs:-?} executions in $secs s: $result"
done
# The table: every target's latest run (this one's and earlier ones' for targets not run now).
for t in graph model_file bundle track_file vmc web_request; do [ -f "build/fuzz/$t.result" ] && rows+=("$(cat "build/fuzz/$t.result")"); done
{
  echo "libFuzzer, ASan + UBSan + LeakSanitizer, up to $runs runs per target (-timeout=10 -malloc_limit_mb=1024), $(nproc) cores, $(date -u +%F)."
  echo
  echo "| target | executions | seconds | exec/s | corpus units | peak RSS MB | result |"
  echo "|---|---|---|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
} > bench/results/fuzz.md
cat bench/results/fuzz.md
exit $status
