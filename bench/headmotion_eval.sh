#!/usr/bin/env bash
# The pooled held-out head-motion evaluation (moodflow headmotion evaluate) on every shared clip with speech and head
# motion: HDTF's seven (speaker = the name before "_clip") and BEAT2's take (read from its full-body BVH), both
# schemes, then the matching settings M x K tried around the defaults. Needs ../shared/data.
# Writes bench/results/headmotion_eval.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/apps/moodflow
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
H=../shared/data/hdtf B=../shared/data/beat2
[ -d "$H/wav" ] || { echo "needs ../shared/data/hdtf: not present" >&2; exit 0; }
args=()
for w in "$H"/wav/*.wav; do s=$(basename "$w" .wav); args+=("${s%%_clip*}=$w:$H/headpose_3dmm/$s.csv"); done
[ -f "$B/2_scott_0_1_1_body.bvh" ] && args+=("scott=$B/2_scott_0_1_1.flac:$B/2_scott_0_1_1_body.bvh")
mkdir -p bench/results
out=bench/results/headmotion_eval.md
"$bin" headmotion evaluate "${args[@]}" > "$out"
{
  echo
  echo "Matching settings (pooled rows only; within, then across):"
  echo
  echo "| M | K | scheme | ours | ours − chance | ours − random |"
  echo "|---|---|---|---|---|---|"
  for mk in "10 10" "5 10" "20 10" "40 10" "10 5" "10 20" "20 20"; do
    set -- $mk
    "$bin" headmotion evaluate "${args[@]}" --phrases "$1" --candidates "$2" | awk -F'|' -v m="$1" -v k="$2" '
      /^scheme:/ { s = $0; sub(/^scheme: /, "", s); sub(/ .*/, "", s) }
      /all pooled/ { printf "| %s | %s | %s |%s|%s|%s|\n", m, k, s, $6, $11, $12 }'
  done
} >> "$out"
cat "$out"
