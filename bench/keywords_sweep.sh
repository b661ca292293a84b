#!/usr/bin/env bash
# keyword_spotter's threshold_scale swept against the transcript cached by bench/keywords.sh
# (bench/results/keywords.md.tsv): the shared speech/ recordings as one half, HDTF and BEAT2 as the other.
# One core. Writes bench/results/keywords_sweep.md.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_keywords
tsv=bench/results/keywords.md.tsv
[ -f "$tsv" ] || { echo "run bench/keywords.sh first (it writes $tsv)" >&2; exit 1; }
out=bench/results/keywords_sweep.md
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
{
  echo "| threshold_scale | speech/*: found of 13 | reports | HDTF + BEAT2: found of 8 | reports |"
  echo "|---|---|---|---|---|"
  for sc in 1e-5 1 1e3 1e6 1e9 1e12; do
    taskset -c 0 "$bin" "$tmp/k.md" "$sc" "$tsv" > /dev/null 2>&1
    awk -F'|' -v sc="$sc" '
      /^\| speech\// { f1 += $6; r1 += $7 }
      /^\| (beat2|hdtf)/ { f2 += $6; r2 += $7 }
      END { printf "| %s | %d | %d | %d | %d |\n", sc, f1, r1, f2, r2 }' "$tmp/k.md"
  done
} > "$out"
cat "$out"
