#!/usr/bin/env bash
# Pitch tracking speed (bench/pitch_bench.cpp) on the real speech in ../shared/data (codec2 read speech and
# CREMA-D 1001), or on the shipped codec2 fixture. Writes bench/results/pitch.md. The accuracy against Praat is
# a test (tests/headmotion/pitch_test.cpp) whose per-file figures the README quotes.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_pitch
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_pitch > /dev/null; }
files=(../shared/data/speech/codec2/*.wav ../shared/data/crema-d/actor1001/wav16k/*.wav)
[ -f "${files[0]}" ] || { tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT; sox -t raw -r 16000 -e signed -b 16 -c 1 tests/fixtures/audio/speech_16k_s16le.raw "$tmp/s.wav"; files=("$tmp/s.wav"); }
mkdir -p bench/results
taskset -c 0 "$bin" bench/results/pitch.md "${files[@]}"
