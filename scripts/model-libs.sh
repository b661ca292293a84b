#!/usr/bin/env bash
# Configures, builds and tests every engine-free model library on its own (tests/standalone): one CMake tree per
# library under build/standalone/, with nothing of the engine or the nodes. The library is linked whole into an empty
# program (an undeclared dependency fails the link) and its own unit tests, where it has them, run against it alone.
# Usage: scripts/model-libs.sh [LIB...]   (default: all of them)
set -euo pipefail
cd "$(dirname "$0")/.."
libs=("$@")
[ ${#libs[@]} -gt 0 ] || libs=(moodflow_common moodflow_face moodflow_landmarks moodflow_bilinear moodflow_shader
                               moodflow_retarget moodflow_headmotion moodflow_retime moodflow_output moodflow_web moodflow_media)
# The trees compile the same sources with the same flags as the main build: let ccache reuse them across folders.
export CCACHE_NOHASHDIR=1
mkdir -p build/standalone
failed=()
for lib in "${libs[@]}"; do
  dir=build/standalone/$lib
  if cmake -S tests/standalone -B "$dir" -DMODEL_LIB="$lib" > "$dir.log" 2>&1 &&
     cmake --build "$dir" -j "$(nproc)" >> "$dir.log" 2>&1 &&
     { [ ! -f "$dir/CTestTestfile.cmake" ] || ctest --test-dir "$dir" -j "$(nproc)" --output-on-failure >> "$dir.log" 2>&1; }; then
    tests=$(grep -oE '[0-9]+ tests? failed out of [0-9]+' "$dir.log" | tail -1 || true)
    echo "$lib: configured, built and linked alone${tests:+; its unit tests: $tests}"
  else
    echo "$lib: FAILED (log: $dir.log)"; tail -20 "$dir.log" || true; failed+=("$lib")
  fi
done
echo "model libraries alone: $((${#libs[@]} - ${#failed[@]})) passed, ${#failed[@]} failed"
[ ${#failed[@]} -eq 0 ]
