#!/usr/bin/env bash
# Per-frame face tracking time (face_tracker's compute time from the engine's statistics, one core),
# at 640x480 (a CREMA-D clip scaled up and looped to 600 frames) and 256x256 (MEAD M030 when present, or
# the CREMA-D clip scaled down), for verify_every = 5 (the default) and 1. Writes bench/results/tracking.md.
set -euo pipefail
cd "$(dirname "$0")/.."
mf=build/release/apps/moodflow
[ -x "$mf" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
src=../shared/data/crema-d/actor1001/video/1001_DFA_NEU_XX.flv
[ -f "$src" ] || src=tests/fixtures/media/crema1001_neu.mp4
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ffmpeg -v error -i "$src" -vf scale=640:480 -c:v libx264 -crf 18 -an "$tmp/one.mp4"
ffmpeg -v error -stream_loop 9 -i "$tmp/one.mp4" -c copy "$tmp/vga.mp4"
small=../shared/data/mead/M030/video/M030_front_happy_level3_001.mp4
[ -f "$small" ] || { ffmpeg -v error -i "$src" -vf "crop=360:360,scale=256:256" -c:v libx264 -crf 18 -an "$tmp/small.mp4"; small=$tmp/small.mp4; }
{
  echo "| input | verify_every | frames | p50 ms | p99 ms | max ms |"
  echo "|---|---|---|---|---|---|"
  for input in "$tmp/vga.mp4:640x480" "$small:256x256"; do
    path=${input%:*}; size=${input##*:}
    for v in 5 1; do
      printf '[[node]]\nid = "v"\ntype = "video_file"\npath = "%s"\n[[node]]\nid = "track"\ntype = "face_tracker"\nverify_every = %s\nin = { frames = "v.frames" }\n[[node]]\nid = "s"\ntype = "null_sink"\nin = { in = "track.face" }\n' "$path" "$v" > "$tmp/g.toml"
      line=$("$mf" run "$tmp/g.toml" --threads 1 --stats 2>&1 | awk '$1 == "track" {print $3, $5}')
      calls=${line%% *}; t=${line##* }
      IFS=/ read -r p50 p99 mx <<< "$t"
      printf '| %s | %s | %s | %.2f | %.2f | %.2f |\n' "$size" "$v" "$calls" "$(echo "$p50/1000" | bc -l)" "$(echo "$p99/1000" | bc -l)" "$(echo "$mx/1000" | bc -l)"
    done
  done
} > bench/results/tracking.md
cat bench/results/tracking.md
