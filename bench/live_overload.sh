#!/usr/bin/env bash
# The live-overload figure: a 30 fps paced source into a 50 ms node (graphs/live_overload.toml), once with
# `latest` on the node's input (the node always takes the newest frame; the rest are dropped and counted)
# and once with `block` (every frame kept). Writes bench/results/live_overload.{md,svg}.
set -euo pipefail
cd "$(dirname "$0")/.."
mf=build/release/apps/moodflow
[ -x "$mf" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for policy in latest block; do
  sed "s/policy = \"latest\"/policy = \"$policy\"/" graphs/live_overload.toml > "$tmp/$policy.toml"
  "$mf" run "$tmp/$policy.toml" --set sink.csv="$tmp/$policy.csv" --set sink.quiet=true --stats 2> "$tmp/$policy.stats"
done
python3 bench/plot_live_overload.py "$tmp" bench/results/live_overload
cat bench/results/live_overload.md
