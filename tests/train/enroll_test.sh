#!/usr/bin/env bash
# `moodflow enroll` end to end in its scripted mode, on the shipped takes of CREMA-D actor 1001 (neutral, happy, angry:
# tests/fixtures/performer/, always run), their speech standing in for the microphone:
#   - the bundle holds every table (face, bilinear, keyshapes, head motion) and the takes with their training file;
#   - each take ends 0.8 s after its voice (within its file), has a face on every frame, and is recognised as its own
#     expression on its held-out frames (3 of 3); the verdict prints the command that starts the puppet;
#   - that command's graph (webcam_puppet.toml, camera and microphone swapped for the happy take) drives an OSC
#     receiver: one Blend/Apply and one LeftEye bone per frame that went through (live drops some under load: at
#     least 80% must); and so does the graph without any bundle;
#   - refused takes, each with its reason: a face too dark to track, no face for over 2 s, a silent microphone; and
#     usage errors (a file count that does not match the expressions).
set -euo pipefail
mf=$(realpath "$1")
cd "$(dirname "$0")/../.."
fx=tests/fixtures/performer
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
for e in neu hap ang; do ffmpeg -v error -y -i "$fx/crema1001_$e.mp4" -ac 1 -ar 16000 "$tmp/$e.wav"; done
cams=$fx/crema1001_neu.mp4,$fx/crema1001_hap.mp4,$fx/crema1001_ang.mp4
mics=$tmp/neu.wav,$tmp/hap.wav,$tmp/ang.wav

"$mf" enroll --auto --out "$tmp/me" --camera-file "$cams" --mic-file "$mics" --sentence "It's eleven o'clock" \
  --snapshots "$tmp/snap" > "$tmp/enroll.log" 2>&1 || { cat "$tmp/enroll.log"; fail "enroll --auto"; }
cat "$tmp/enroll.log"
for table in face bilinear keyshapes headmotion; do
  grep -q "^\[$table\]" "$tmp/me/performer.toml" || fail "no [$table] in the enrolled bundle's performer.toml"
done
for f in takes/training.toml takes/neutral/video.mkv takes/happy/audio.wav takes/angry/pose.csv keymorphs.toml; do
  [ -s "$tmp/me/$f" ] || fail "$f missing from the enrolled bundle"
done
for e in neutral happy angry; do
  line=$(grep -E "^  $e " "$tmp/enroll.log") || fail "no verdict line for $e"
  echo "$line" | grep -q "recognised as $e on its held-out" || fail "$e: $line"
  # tracked N of N frames: a face on every frame of these takes
  echo "$line" | awk '{ for (i = 1; i <= NF; i++) if ($i == "tracked") exit !($(i + 1) == $(i + 3) && $(i + 1) > 40) }' || fail "$e: $line"
  [ -s "$tmp/snap/enroll_${e}_recording.png" ] || fail "no snapshot of the $e take's window"
done
grep -q "3 of 3 takes recognised as their own expression" "$tmp/enroll.log" || fail "not 3 of 3 recognised"
grep -q "moodflow run graphs/webcam_puppet.toml --arg performer=$tmp/me" "$tmp/enroll.log" || fail "the verdict does not give the puppet command"
# Each take ends 0.8 s after its voice: within the file (the takes are 2.0-2.3 s long with speech to the end).
awk '/accepted: /{ s = $2; sub("s,", "", s); if (s + 0 < 1.5 || s + 0 > 2.5) bad = 1 } END { exit bad }' "$tmp/enroll.log" || fail "a take's length is off"

# The puppet, with the bundle and without one: VMC to an OSC receiver.
if command -v oscdump > /dev/null; then
  port=$((39600 + RANDOM % 300))
  frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$fx/crema1001_hap.mp4")
  for mode in enrolled geometric; do
    oscdump -L "$port" > "$tmp/osc_$mode.txt" 2>&1 &
    dump=$!
    sleep 0.5
    perf=()
    [ $mode = enrolled ] && perf=(--arg "performer=$tmp/me")
    "$mf" run graphs/webcam_puppet.toml "${perf[@]}" --set cam.type=video_file --set "cam.path=$fx/crema1001_hap.mp4" \
      --set cam.width=0 --set cam.height=0 --set mic.type=audio_file --set "mic.path=$tmp/hap.wav" --set preview.window=false \
      --set "vmc.port=$port" --set "csv.path=$tmp/live_$mode.csv" --set monitor.port=0 > "$tmp/live_$mode.log" 2>&1 ||
      { cat "$tmp/live_$mode.log"; kill $dump; fail "webcam_puppet.toml ($mode)"; }
    sleep 0.5
    kill $dump
    applies=$(grep -c '/VMC/Ext/Blend/Apply' "$tmp/osc_$mode.txt" || true)
    eyes=$(grep -c '"LeftEye"' "$tmp/osc_$mode.txt" || true)
    # Live, the camera's edge keeps the latest frame: on a loaded machine some are dropped before the tracker. Every
    # frame that went through (a CSV row) must reach the receiver, and most must go through.
    rows=$(($(wc -l < "$tmp/live_$mode.csv") - 1))
    echo "live ($mode): $applies Blend/Apply and $eyes LeftEye bones for $rows frames through of $frames"
    [ "$applies" = "$rows" ] || fail "live ($mode): $applies Blend/Apply for $rows frames"
    [ "$eyes" = "$rows" ] || fail "live ($mode): $eyes LeftEye bones for $rows frames"
    [ $((rows * 10)) -ge $((frames * 8)) ] || fail "live ($mode): only $rows of $frames frames went through"
  done
else
  echo "oscdump (liblo-tools) missing: the live check is not run"
fi

# Refusals (scripted: an error naming the take and the reason).
refused() {  # NAME EXPECTED_REASON CAMERA_FILES MIC_FILES
  if "$mf" enroll --auto --expressions neutral,happy --out "$tmp/r_$1" --camera-file "$3" --mic-file "$4" > "$tmp/r_$1.log" 2>&1; then
    cat "$tmp/r_$1.log"; fail "$1: the take was accepted"
  fi
  grep -q "refused: .*$2" "$tmp/r_$1.log" || { cat "$tmp/r_$1.log"; fail "$1: not refused for '$2'"; }
  echo "$1: $(grep -o 'refused: .*' "$tmp/r_$1.log")"
}
ffmpeg -v error -y -i "$fx/crema1001_neu.mp4" -vf "eq=brightness=-0.6:contrast=0.5" -an -c:v libx264 "$tmp/dark.mp4"
refused dark "too dark" "$tmp/dark.mp4,$fx/crema1001_hap.mp4" "$tmp/neu.wav,$tmp/hap.wav"
# 4 s of the take with a gray box over the face from 0.5 to 3 s (the frame stays bright), with 4 s of its speech.
ffmpeg -v error -y -stream_loop 1 -i "$fx/crema1001_neu.mp4" -vf "drawbox=x=100:y=0:w=280:h=360:color=gray:t=fill:enable='between(t,0.5,3)'" \
  -an -c:v libx264 "$tmp/hidden.mp4"
ffmpeg -v error -y -stream_loop 1 -i "$tmp/neu.wav" "$tmp/neu2.wav"
refused noface "no face for" "$tmp/hidden.mp4,$fx/crema1001_hap.mp4" "$tmp/neu2.wav,$tmp/hap.wav"
ffmpeg -v error -y -f lavfi -i anullsrc=r=16000:cl=mono -t 2.5 "$tmp/silence.wav"
refused silent "microphone is silent" "$fx/crema1001_neu.mp4,$fx/crema1001_hap.mp4" "$tmp/silence.wav,$tmp/hap.wav"
if "$mf" enroll --auto --out "$tmp/u" --camera-file "$fx/crema1001_neu.mp4" --mic-file "$tmp/neu.wav" > "$tmp/u.log" 2>&1; then
  fail "one file for three expressions was accepted"
fi
grep -q "one file each per expression" "$tmp/u.log" || { cat "$tmp/u.log"; fail "the usage error does not say what is wrong"; }
echo "PASS"
