#!/usr/bin/env bash
# ThreadSanitizer on the threads the test suite's unit tests do not reach: output::Window's display thread (enroll's
# window, the preview's), the preview's drawing thread and the held verify search, in webcam_puppet.toml run live on a
# swapped camera with its preview window, then `moodflow enroll --auto --window`, both on a virtual display (Xvfb).
# Run by scripts/sanitize.sh tsan after the suite; exit 1 on any report. Usage: scripts/tsan-live.sh [TSAN_MOODFLOW]
set -u
cd "$(dirname "$0")/.."
mf=${1:-build/tsan/apps/moodflow}
fx=tests/fixtures/performer
tmp=$(mktemp -d)
command -v Xvfb > /dev/null || { echo "tsan-live: Xvfb is not installed (scripts/install-deps.sh)"; exit 1; }
n=90; while [ -e "/tmp/.X11-unix/X$n" ] || [ -e "/tmp/.X$n-lock" ]; do n=$((n + 1)); done
Xvfb :$n -screen 0 1280x800x24 -nolisten tcp -noreset > /dev/null 2>&1 &
x=$!
sleep 1
export DISPLAY=:$n
export TSAN_OPTIONS="halt_on_error=0:second_deadlock_stack=1:suppressions=$PWD/scripts/tsan.supp:log_path=$tmp/tsan"
ffmpeg -v error -y -i $fx/crema1001_hap.mp4 -ac 1 -ar 16000 $tmp/hap.wav
ffmpeg -v error -y -i $fx/crema1001_neu.mp4 -ac 1 -ar 16000 $tmp/neu.wav
$mf run graphs/webcam_puppet.toml --set cam.type=video_file --set cam.path=$fx/crema1001_hap.mp4 --set cam.width=0 --set cam.height=0 \
  --set cam.loop=true --set cam.duration=6 --set mic.type=audio_file --set mic.path=$tmp/hap.wav --set vmc.port=39777 \
  --set monitor.port=0 --set csv.path=$tmp/p.csv > $tmp/puppet.log 2>&1
echo "webcam_puppet (preview window, live): rc=$? rows=$(($(wc -l < $tmp/p.csv) - 1))"
$mf enroll --auto --window --expressions neutral,happy --out $tmp/me --camera-file $fx/crema1001_neu.mp4,$fx/crema1001_hap.mp4 \
  --mic-file $tmp/neu.wav,$tmp/hap.wav > $tmp/enroll.log 2>&1
echo "enroll --auto --window: rc=$? $(grep -c accepted $tmp/enroll.log) takes accepted"
kill $x
reports=$(cat $tmp/tsan* 2> /dev/null | grep -c "WARNING: ThreadSanitizer")
echo "TSan reports: $reports"
cat $tmp/tsan* 2> /dev/null | grep -A24 "WARNING: ThreadSanitizer" | head -120
rm -rf "$tmp"
[ "$reports" = 0 ]
