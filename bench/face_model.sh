#!/usr/bin/env bash
# The performer model on real clips (bench/face_model_bench.cpp): PCA round trip (reconstruction error versus
# components kept, training and held-out frames) and the per-frame cost of the facial configuration. Uses
# CREMA-D actor 1001's six clips when ../shared/data is present, else the shipped CREMA-D fixture clip.
# Writes bench/results/face_model.md, pca_roundtrip.csv and pca_roundtrip.svg.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/release/bench/bench_face_model
[ -x "$bin" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target bench_face_model > /dev/null; }
clips=(../shared/data/crema-d/actor1001/video/*.flv)
[ -f "${clips[0]}" ] || clips=(tests/fixtures/media/crema1001_neu.mp4)
mkdir -p bench/results
taskset -c 0 "$bin" bench/results "${clips[@]}"
python3 bench/plot_pca_roundtrip.py bench/results/pca_roundtrip.csv bench/results/pca_roundtrip.svg
echo "figure: bench/results/pca_roundtrip.svg"
