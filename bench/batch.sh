#!/usr/bin/env bash
# `moodflow batch` throughput on real clips (../shared/data; exits 77 without it): graphs/batch_track.toml with a
# performer trained from the shipped takes, over
#   short: 25 dialogue-length takes (CREMA-D 1001's six, MEAD M030's eight, GRID's eleven; 2-5 s each)
#   long:  HDTF's seven talks (7-30 s each)
# at --jobs 1 and 2, alternated (1, 2, 1, 2: the machine's drift falls on both), each into a fresh folder. Then the
# cost of a take that is not its frames: `moodflow run` of a one-frame clip, five times (process start, graph load,
# model loading; the run report's open-to-close time separates the graph run from the rest).
# Writes bench/results/batch.md. Usage: bench/batch.sh [ROUNDS]   (default 2)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
mf=$PWD/build/release/apps/moodflow
data=../shared/data
[ -d $data/crema-d ] && [ -d $data/hdtf ] && [ -d $data/mead ] && [ -d $data/grid ] || { echo "bench/batch.sh: needs ../shared/data"; exit 77; }
[ -x "$mf" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
source tests/product/checks.sh
source tests/batch/batch_checks.sh
train_shipped "$tmp"
P=(--arg "performer=$tmp/performer")
g=graphs/batch_track.toml

mkdir -p "$tmp/short" "$tmp/long"
for f in $data/crema-d/actor1001/video/*.flv $data/mead/M030/video/*.mp4 $data/grid/*.mpg; do ln -s "$(realpath "$f")" "$tmp/short/"; done
for f in $data/hdtf/video/*.mp4; do ln -s "$(realpath "$f")" "$tmp/long/"; done
video_s() { for f in "$1"/*; do ffprobe -v error -show_entries format=duration -of csv=p=0 "$f"; done | awk '{s += $1} END {printf "%.1f", s}'; }
frames() { for f in "$1"/*; do frames_of "$f"; done | awk '{s += $1} END {print s}'; }

declare -A wall
for set in short long; do
  for r in $(seq 1 "$rounds"); do
    for j in 1 2; do
      o=$tmp/out_${set}_${j}_$r
      t0=$(date +%s.%N)
      "$mf" batch $g --inputs "$tmp/$set/*" --out "$o" -j $j "${P[@]}" > "$o.log" 2>&1 || { cat "$o.log"; echo "bench/batch.sh: a take failed"; exit 1; }
      t=$(echo "$(date +%s.%N) - $t0" | bc)
      wall[$set,$j]="${wall[$set,$j]:-} $t"
      echo "$set --jobs $j round $r: $t s"
    done
  done
done

# The fixed cost of a take: a one-frame clip.
ffmpeg -v error -i tests/fixtures/performer/crema1001_neu.mp4 -frames:v 1 -an "$tmp/one.mp4"
mkdir -p "$tmp/one"
overhead=() graph=()
for i in 1 2 3 4 5; do
  t0=$(date +%s.%N)
  "$mf" run $g --arg "input=$tmp/one.mp4" --arg "out=$tmp/one" "${P[@]}" --report "$tmp/one.json" > /dev/null 2>&1
  overhead+=("$(echo "$(date +%s.%N) - $t0" | bc)")
  graph+=("$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["seconds"])' "$tmp/one.json")")
done
# The process alone: `moodflow --version` (the dynamic linker and the static initialisers, nothing else).
bare=()
for i in 1 2 3 4 5; do
  t0=$(date +%s.%N); "$mf" --version > /dev/null; bare+=("$(echo "$(date +%s.%N) - $t0" | bc)")
done
med() { printf '%s\n' "$@" | sort -g | awk '{a[NR] = $1} END {print (NR % 2 ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2)}'; }
oh=$(printf '%.2f' "$(med "${overhead[@]}")"); og=$(printf '%.2f' "$(med "${graph[@]}")"); ob=$(printf '%.2f' "$(med "${bare[@]}")")

mean() { echo "$@" | tr ' ' '\n' | awk 'NF {s += $1; n++} END {printf "%.1f", s / n}'; }
out=bench/results/batch.md
mkdir -p bench/results
{
  echo "# moodflow batch: throughput on real clips"
  echo
  echo "\`bench/batch.sh\`, $(date -u +%Y-%m-%d), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')), commit $(git rev-parse --short HEAD)."
  echo "graphs/batch_track.toml (tracking, factoring, retargeting, blend; CSV + BVH) with a performer trained on the shipped takes;"
  echo "--jobs 1 and 2 alternated, $rounds rounds each, the mean of the rounds' wall times (every take done in every round)."
  echo
  echo "| set | takes | video | frames | --jobs | wall (mean) | rounds | takes per hour | video seconds per second |"
  echo "|---|---|---|---|---|---|---|---|---|"
  for set in short long; do
    n=$(ls "$tmp/$set" | wc -l); vs=$(video_s "$tmp/$set"); fr=$(frames "$tmp/$set")
    for j in 1 2; do
      w=$(mean ${wall[$set,$j]})
      echo "| $set | $n | ${vs} s | $fr | $j | ${w} s | $(printf "%.1f " ${wall[$set,$j]}) | $(echo "$n * 3600 / $w" | bc) | $(echo "scale=2; $vs / $w" | bc) |"
    done
  done
  echo
  echo "The fixed cost of one take (a one-frame clip, median of 5): ${oh} s for the whole \`moodflow run\` process, of which"
  echo "${og} s is the graph's open-to-close (opening the nodes: the performer's models, the landmark model) and the rest"
  echo "process start-up and graph loading. Runs: $(printf '%.2f ' "${overhead[@]}")s; open-to-close: $(printf '%.2f ' "${graph[@]}")s."
  echo "The process alone (\`moodflow --version\`, median of 5): ${ob} s ($(printf '%.2f ' "${bare[@]}")s): the dynamic linker binding"
  echo "the $(ldd "$mf" | wc -l) shared libraries the binary loads, most of them through OpenCV's videoio and imgcodecs."
} > "$out"
cat "$out"
