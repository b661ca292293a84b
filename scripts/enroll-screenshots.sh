#!/usr/bin/env bash
# docs/enroll.png: the enrolment window on a virtual display (Xvfb) in its countdown, recording and review states, as
# tests/train/enroll_window_test.sh captures them while it types the keys.
# Usage: scripts/enroll-screenshots.sh [MOODFLOW]   (default build/release/apps/moodflow)
set -euo pipefail
cd "$(dirname "$0")/.."
mf=${1:-build/release/apps/moodflow}
shots=$(mktemp -d)
trap 'rm -rf "$shots"' EXIT
MOODFLOW_SHOTS=$shots bash tests/train/enroll_window_test.sh "$mf" > "$shots/test.log" 2>&1 || { cat "$shots/test.log"; exit 1; }
ffmpeg -v error -y -i "$shots/shot_countdown.png" -i "$shots/shot_recording.png" -i "$shots/shot_review.png" \
  -filter_complex "[0][1][2]hstack=inputs=3,scale=1200:-1" docs/enroll.png
echo "wrote docs/enroll.png"
