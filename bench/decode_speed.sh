#!/usr/bin/env bash
# Decode speed of a 640x480 H.264 file through a null graph (video_file -> null_sink, replay mode, one
# decoder thread): how many times faster than real time. The file is made from a real clip (CREMA-D
# 1001, looped to 30 s and scaled to 640x480 with libx264) into a temp dir. Writes bench/results/decode.md.
set -euo pipefail
cd "$(dirname "$0")/.."
src=../shared/data/crema-d/actor1001/video/1001_DFA_NEU_XX.flv
[ -f "$src" ] || src=tests/fixtures/media/crema1001_neu.mp4
mf=build/release/apps/moodflow
[ -x "$mf" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ffmpeg -v error -i "$src" -vf scale=640:480 -c:v libx264 -preset medium -crf 20 -an "$tmp/one.mp4"
ffmpeg -v error -stream_loop -1 -i "$tmp/one.mp4" -t 30 -c copy "$tmp/vga.mp4"
frames=$(ffprobe -v error -select_streams v:0 -count_frames -show_entries stream=nb_read_frames -of csv=p=0 "$tmp/vga.mp4")
cat > "$tmp/g.toml" <<G
[[node]]
id = "video"
type = "video_file"
path = "$tmp/vga.mp4"
[[node]]
id = "sink"
type = "null_sink"
in = { in = "video.frames" }
G
best=0
for backend in ffmpeg opencv; do
  for r in 1 2 3; do
    start=$(date +%s.%N)
    "$mf" run "$tmp/g.toml" --set video.backend="$backend" > /dev/null 2>&1
    end=$(date +%s.%N)
    echo "$backend $(echo "$end - $start" | bc -l)" >> "$tmp/times"
  done
done
python3 - "$tmp/times" "$frames" > bench/results/decode.md <<'PY'
import sys, statistics
t = {}
for line in open(sys.argv[1]):
    b, s = line.split(); t.setdefault(b, []).append(float(s))
frames = int(sys.argv[2])
print("| decoder backend | 30 s of 640x480 H.264 (%d frames) decoded in | frames/s | × real time |" % frames)
print("|---|---|---|---|")
for b, v in t.items():
    m = statistics.median(v)
    print(f"| `{b}` | {m:.2f} s | {frames / m:,.0f} | {30 / m:.1f}× |")
PY
cat bench/results/decode.md
