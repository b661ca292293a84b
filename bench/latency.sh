#!/usr/bin/env bash
# Glass-to-output latency of the live path (graphs/latency_bench.toml: a recording paced at 30 fps, 640x480, through
# tracking, factoring, retargeting, blend, VMC, preview and CSV), side by side in one run: the tracker's verify search
# async (in the background, no frame waiting for it: live mode's default) with the landmark cascade cut to 7 of its 15
# levels (as graphs/webcam_puppet.toml runs it); in the background with the next frame waiting for it, at 15 and 7
# levels; inline; and the waiting background search at 7 levels without run-to-completion
# (MOODFLOW_RUN_TO_COMPLETION=0, every hop between worker nodes through the pool). Then the async configuration again,
# RUNS times, each run reported (the machine is noisy: one run's p99 says little). Latency = from the frame's arrival in the graph to each stage's output;
# glass-to-VMC is vmc_sender's (to the UDP send). Writes bench/results/latency.md and the default run's Chrome trace
# (bench/results/latency_trace.json.gz, of the webcam_puppet configuration). Usage: bench/latency.sh [SECONDS] [RUNS]
# (default 60 s per configuration, 3 repeated runs)
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
runs=${2:-3}
mf=build/release/apps/moodflow
[ -x "$mf" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fx=tests/fixtures/performer
bash scripts/train-performer.sh "$mf" "$tmp/train" neutral=$fx/crema1001_neu.mp4 happy=$fx/crema1001_hap.mp4 angry=$fx/crema1001_ang.mp4 > /dev/null
p=$tmp/train/performer
perf=(--arg "performer=$p")
# One continuous recording, the take repeated for the whole run, as a camera gives it: the graph's own `loop` would
# start a new pass at every repetition (the restart bit), and each pass starts with a whole-frame face detection
# (about 30 ms), every 1.9 s, which would be all of the p99. The seams are small jumps of the head.
ffmpeg -v error -stream_loop -1 -i $fx/crema1001_hap.mp4 -t "$((secs + 2))" -an -c:v libx264 -crf 16 -g 30 "$tmp/continuous.mp4"
perf+=(--set "cam.path=$tmp/continuous.mp4" --set cam.loop=false)
configs=("async:7:1" "background:0:1" "inline:0:1" "background:7:1" "background:7:0")
for r in $(seq 2 "$runs"); do configs+=("async:7:1:$r"); done
for c in "${configs[@]}"; do
  IFS=: read -r mode levels rtc run <<< "$c"
  MOODFLOW_RUN_TO_COMPLETION=$rtc "$mf" run graphs/latency_bench.toml "${perf[@]}" --set "track.verify=$mode" --set "track.cascade_levels=$levels" --set "cam.duration=$secs" \
    --set "csv.path=$tmp/$c.csv" --set vmc.port=39541 --stats --trace "$tmp/$c.json" > "$tmp/$c.txt" 2>&1
done
ms() { awk -v v="$1" 'BEGIN { printf "%.2f", v / 1000 }'; }
{
  echo "Glass-to-output latency at 30 fps, 640x480, ${secs} s per configuration (ms from the frame's arrival; 30 warm-up frames left out"
  echo "of the per-stage sinks). Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')."
  echo
  echo "| verify search, cascade levels (scheduling) | stage | p50 | p99 | max |"
  echo "|---|---|---|---|---|"
  for c in "${configs[@]}"; do
    IFS=: read -r mode levels rtc run <<< "$c"; [ -n "$run" ] && continue; [ "$levels" = 0 ] && levels=15
    label="$mode, $levels"; [ "$rtc" = 0 ] && label="$label, run-to-completion off"
    for s in at_track at_factor at_blend; do
      # The sink's own summary line: node 'at_track' (latency_sink): N packets, latency p50 X us, p99 Y us, max Z us
      read -r p50 p99 mx < <(awk -v s="'$s'" '$2 == s && $3 == "(latency_sink):" { gsub(/us,?/, ""); print $8, $10, $12 }' "$tmp/$c.txt")
      echo "| $label | ${s#at_} output | $(ms "$p50") | $(ms "$p99") | $(ms "$mx") |"
    done
    IFS=/ read -r p50 p99 mx < <(awk '$1 == "vmc" { print $NF }' "$tmp/$c.txt")
    echo "| $label | **VMC sent (glass to VMC)** | **$(ms "$p50")** | **$(ms "$p99")** | $(ms "$mx") |"
    IFS=/ read -r p50 p99 mx < <(awk '$1 == "track" { print $5 }' "$tmp/$c.txt")
    echo "| $label | tracker compute | $(ms "$p50") | $(ms "$p99") | $(ms "$mx") |"
  done
  echo
  echo "VMC p99 includes the first (cold) frames; the per-stage sinks leave 30 out."
  echo
  echo "The webcam_puppet configuration (async, 7 levels), run after run (the first is the one above):"
  echo
  echo "| run | glass to VMC p50 | p99 | max | tracker compute p50 | p99 | max |"
  echo "|---|---|---|---|---|---|---|"
  for c in "${configs[@]}"; do
    IFS=: read -r mode levels rtc run <<< "$c"; [ "$mode:$levels:$rtc" = async:7:1 ] || continue
    IFS=/ read -r v50 v99 vmx < <(awk '$1 == "vmc" { print $NF }' "$tmp/$c.txt")
    IFS=/ read -r t50 t99 tmx < <(awk '$1 == "track" { print $5 }' "$tmp/$c.txt")
    echo "| ${run:-1} | $(ms "$v50") | $(ms "$v99") | $(ms "$vmx") | $(ms "$t50") | $(ms "$t99") | $(ms "$tmx") |"
  done
} > bench/results/latency.md
gzip -c "$tmp/async:7:1.json" > bench/results/latency_trace.json.gz
cat bench/results/latency.md
