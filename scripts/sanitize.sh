#!/usr/bin/env bash
# The test suite under the sanitizers (issue #8): the whole suite with ASan + UBSan (the `asan` preset), then the
# engine and node tests with ThreadSanitizer (the `tsan` preset), then live graphs with their windows under it
# (scripts/tsan-live.sh). Each failure is a sanitizer report in the test's
# output. Takes a while on 2 cores (two more full builds); CI runs the release suite and the fuzz corpus replays.
# Writes a summary to bench/results/sanitize_PRESET.md. Usage: scripts/sanitize.sh [asan|tsan]   (default both)
set -uo pipefail
cd "$(dirname "$0")/.."
which=${1:-both}
jobs=$(nproc)
rc=0
summary() {  # summary PRESET WHAT START LOG
  { echo "$1 ($2), $(date -u +%F), $(( $(date +%s) - $3 )) s: $(grep -E 'tests passed' "$4" | tail -1)"
    echo; grep -E '^\s+[0-9]+ - ' "$4" | sed 's/^/    /' || true; } > "bench/results/sanitize_$1.md"
  cat "bench/results/sanitize_$1.md"
}
if [ "$which" = both ] || [ "$which" = asan ]; then
  cmake --preset asan -DMOODFLOW_BUILD_TESTS=ON > /dev/null && cmake --build --preset asan -j "$jobs" > build/asan.log 2>&1 || { tail -20 build/asan.log; exit 1; }
  start=$(date +%s)
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1 ctest --preset asan -j "$jobs" --timeout 1800 > build/asan_tests.log 2>&1 || rc=1
  summary asan "the whole suite" "$start" build/asan_tests.log
fi
if [ "$which" = both ] || [ "$which" = tsan ]; then
  cmake --preset tsan -DMOODFLOW_BUILD_TESTS=ON > /dev/null && cmake --build --preset tsan -j "$jobs" > build/tsan.log 2>&1 || { tail -20 build/tsan.log; exit 1; }
  start=$(date +%s)
  TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/scripts/tsan.supp ctest --preset tsan -j "$jobs" -L 'engine|io|tracking|bilinear|retarget|headmotion|retime|output' --timeout 1800 > build/tsan_tests.log 2>&1 || rc=1
  summary tsan "the engine and node tests" "$start" build/tsan_tests.log
  # The live threads the unit tests do not reach (windows on Xvfb, the preview's drawer, the held verify search).
  bash scripts/tsan-live.sh build/tsan/apps/moodflow > build/tsan_live.log 2>&1 || rc=1
  { echo; echo "Live graphs with their windows on Xvfb (scripts/tsan-live.sh):"; echo; sed 's/^/    /' build/tsan_live.log | head -40; } >> bench/results/sanitize_tsan.md
fi
exit $rc
