#!/usr/bin/env bash
# `moodflow enroll` with its window and its keys, on a virtual display (Xvfb), the keys typed by xdotool (XTEST, as a
# keyboard would), the shipped CREMA-D takes played live in place of the camera and the microphone (each take's
# speech padded with 7 s of room noise before and 4 s after, so that it falls inside the take):
#   - the window shows the take's image: its size is the camera's, and what the screen shows in the waiting and
#     review states matches the image enroll draws for them (--snapshots), where an empty window would not;
#   - space starts the countdown, then the take; R retakes; a take ends by itself 0.8 s after the voice ends, or on
#     space; Enter accepts; a take with no voice in it is refused and asked again; the three takes are trained and
#     recognised (the verdict);
#   - Esc stops the enrolment, and the takes so far stay; so does closing its window;
#   - the preview node's window (webcam_puppet.toml) shows its canvas too, and q in it, or closing it, ends the run
#     (exit 0, the CSV whole).
# A window is closed as a window manager's close button does it (WM_DELETE_WINDOW: tests/train/wm_close.py), since
# the Xvfb display has no window manager.
# Skips (77) without Xvfb or xdotool (scripts/install-deps.sh installs both). MOODFLOW_SHOTS=DIR keeps the
# screenshots (docs/enroll.png is made from them: scripts/enroll-screenshots.sh).
set -euo pipefail
mf=$(realpath "$1")
cd "$(dirname "$0")/../.."
for tool in Xvfb xdotool ffmpeg sox python3; do
  command -v "$tool" > /dev/null || { echo "SKIP: $tool is not installed (scripts/install-deps.sh)"; exit 77; }
done
fx=tests/fixtures/performer
tmp=$(mktemp -d)
xvfb=""
cleanup() {
  [ -n "${enroll_pid:-}" ] && kill "$enroll_pid" 2> /dev/null || true
  [ -n "$xvfb" ] && kill "$xvfb" 2> /dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; [ -f "$tmp/enroll.log" ] && sed 's/^/  enroll: /' "$tmp/enroll.log"; exit 1; }

# A free display. -noreset: an X server with no client left resets itself, and a client that connects in that
# moment is dropped (Qt then aborts the run: "could not connect to display"); between two runs here, only the
# short-lived xdotool calls are connected.
n=90
while [ -e "/tmp/.X11-unix/X$n" ] || [ -e "/tmp/.X$n-lock" ]; do n=$((n + 1)); done
Xvfb ":$n" -screen 0 1280x800x24 -nolisten tcp -noreset > "$tmp/xvfb.log" 2>&1 &
xvfb=$!
export DISPLAY=":$n"
for _ in $(seq 100); do xdotool getdisplaygeometry > /dev/null 2>&1 && break; sleep 0.1; done
xdotool getdisplaygeometry > /dev/null 2>&1 || { cat "$tmp/xvfb.log"; fail "Xvfb :$n did not start"; }

for e in neu hap ang; do
  ffmpeg -v error -y -i "$fx/crema1001_$e.mp4" -ac 1 -ar 16000 "$tmp/$e.wav"
  sox -n -r 16000 -c 1 -b 16 "$tmp/pre.wav" synth 7 whitenoise vol 0.003
  sox -n -r 16000 -c 1 -b 16 "$tmp/post.wav" synth 4 whitenoise vol 0.003
  sox "$tmp/pre.wav" "$tmp/$e.wav" "$tmp/post.wav" "$tmp/${e}_live.wav"
done
w_video=$(ffprobe -v error -select_streams v:0 -show_entries stream=width -of csv=p=0 "$fx/crema1001_neu.mp4")
h_video=$(ffprobe -v error -select_streams v:0 -show_entries stream=height -of csv=p=0 "$fx/crema1001_neu.mp4")

window_id() {  # TITLE: the window's id, once it is mapped (10 s at most)
  local id=""
  for _ in $(seq 100); do
    id=$(xdotool search --onlyvisible --name "^$1\$" 2> /dev/null | head -1 || true)
    [ -n "$id" ] && break
    sleep 0.1
  done
  echo "$id"
}
shot() {  # WINDOW OUT.png: what the screen shows of the window
  eval "$(xdotool getwindowgeometry --shell "$1")"
  ffmpeg -v error -y -f x11grab -video_size "${WIDTH}x${HEIGHT}" -i "$DISPLAY+$X,$Y" -frames:v 1 "$2"
}
size() { eval "$(xdotool getwindowgeometry --shell "$1")"; echo "${WIDTH}x${HEIGHT}"; }
gray() { ffmpeg -v error -i "$1" -f rawvideo -pix_fmt gray -; }
# The spread (std) of an image's gray levels, and the mean absolute difference of two images of one size.
spread() { gray "$1" | python3 -c "import sys, statistics; print(round(statistics.pstdev(sys.stdin.buffer.read()), 1))"; }
differ() {
  python3 - "$1" "$2" <<'EOF'
import subprocess, sys
a, b = (subprocess.run(["ffmpeg", "-v", "error", "-i", f, "-f", "rawvideo", "-pix_fmt", "gray", "-"], capture_output=True, check=True).stdout for f in sys.argv[1:])
print(round(sum(abs(x - y) for x, y in zip(a, b)) / max(1, min(len(a), len(b))), 1) if len(a) == len(b) else "size")
EOF
}
key() {  # KEY: typed into the enrolment window
  local id
  id=$(window_id "moodflow enroll")
  [ -n "$id" ] || fail "no enrolment window to type '$1' into"
  xdotool windowfocus --sync "$id" key "$1"
}
wait_log() {  # TEXT SECONDS: until the log says it
  for _ in $(seq $(($2 * 10))); do grep -qF -- "$1" "$tmp/enroll.log" && return 0; sleep 0.1; done
  fail "enroll did not say '$1' within $2 s"
}
same_as_drawn() {  # SCREENSHOT SNAPSHOT WHAT
  local d s
  d=$(differ "$1" "$2")
  s=$(spread "$1")
  echo "window, $3: ${w_video}x${h_video} on the screen, gray spread $s, mean difference from the image enroll drew $d"
  [ "$d" != size ] || fail "$3: the screenshot and the drawn image differ in size"
  python3 -c "import sys; sys.exit(not ($s > 20 and $d < 20))" || fail "$3: the window does not show the drawn image (spread $s, difference $d)"
}

cams=$fx/crema1001_neu.mp4,$fx/crema1001_hap.mp4,$fx/crema1001_ang.mp4
mics=$tmp/neu_live.wav,$tmp/hap_live.wav,$tmp/ang_live.wav
"$mf" enroll --out "$tmp/me" --camera-file "$cams" --mic-file "$mics" --snapshots "$tmp/snap" > "$tmp/enroll.log" 2>&1 &
enroll_pid=$!
id=$(window_id "moodflow enroll")
[ -n "$id" ] || fail "the enrolment window did not open"
wait_log "take 1 of 3: neutral (space to start)" 10
sleep 1
[ "$(size "$id")" = "${w_video}x${h_video}" ] || fail "the window is $(size "$id"), the camera's image ${w_video}x${h_video}"
shot "$id" "$tmp/shot_waiting.png"
same_as_drawn "$tmp/shot_waiting.png" "$tmp/snap/enroll_neutral_waiting.png" "waiting for space"

# Take 1: space, the countdown, the take; it ends by itself after the voice (7.0-9.1 s into the file); R retakes.
key space
sleep 1.2
shot "$id" "$tmp/shot_countdown.png"
sleep 3.3
shot "$id" "$tmp/shot_recording.png"
for _ in $(seq 80); do [ -s "$tmp/snap/enroll_neutral_review.png" ] && break; sleep 0.1; done
[ -s "$tmp/snap/enroll_neutral_review.png" ] || fail "take 1 did not end by itself 0.8 s after the voice"
sleep 0.5
shot "$id" "$tmp/shot_review.png"
same_as_drawn "$tmp/shot_review.png" "$tmp/snap/enroll_neutral_review.png" "the take under review"
key r
wait_log "  retake" 10
# A take: space, then either space again after STOP s or (STOP 0) the end of the voice, until the review, then Enter.
take() {  # EXPRESSION STOP
  local review="$tmp/snap/enroll_$1_review.png"
  rm -f "$review"
  sleep 0.5
  key space
  [ "$2" = 0 ] || { sleep "$2"; key space; }
  for _ in $(seq 150); do [ -s "$review" ] && break; sleep 0.1; done
  [ -s "$review" ] || fail "the $1 take did not end ($([ "$2" = 0 ] && echo 'by the voice' || echo 'on space'))"
  key Return
}
# Take 1 again, ended by the voice, accepted.
wait_log "take 1 of 3: neutral (space to start)" 10
take neutral 0
# Take 2: stopped with space 1.5 s into the recording, before the voice: refused as silent, and asked again.
wait_log "take 2 of 3: happy" 10
take happy 4.5
wait_log "refused: the microphone is silent" 10
# Again, stopped with space mid-speech (7 s after the first space: the file at about 8 s), accepted.
wait_log "take 2 of 3: happy" 10
take happy 7
wait_log "take 3 of 3: angry" 10
take angry 0
wait "$enroll_pid" || fail "enroll exited with $?"
enroll_pid=""
cat "$tmp/enroll.log"
[ "$(grep -c '^  retake' "$tmp/enroll.log")" = 1 ] || fail "R did not retake exactly once"
mapfile -t lengths < <(sed -nE 's/^  accepted: ([0-9.]+) s.*/\1/p' "$tmp/enroll.log")
[ "${#lengths[@]}" = 3 ] || fail "${#lengths[@]} takes accepted, not 3"
# Take 2 was stopped by space about 4 s after it began, mid-speech; takes 1 and 3 ran on to 0.8 s after the voice.
python3 -c "import sys; l = [float(x) for x in sys.argv[1:]]; sys.exit(not (3.0 <= l[1] <= 5.0 and l[0] > l[1] + 0.8 and l[2] > l[1] + 0.8))" "${lengths[@]}" ||
  fail "take lengths ${lengths[*]}: take 2 should be the one space stopped about 4 s in"
[ "$(grep -c 'refused: the microphone is silent' "$tmp/enroll.log")" = 1 ] || fail "the silent take was not refused once"
grep -q "3 of 3 takes recognised as their own expression" "$tmp/enroll.log" || fail "not 3 of 3 recognised"

# Esc stops the enrolment; the first take stays.
"$mf" enroll --out "$tmp/esc" --expressions neutral,happy --camera-file "$fx/crema1001_neu.mp4,$fx/crema1001_hap.mp4" \
  --mic-file "$tmp/neu_live.wav,$tmp/hap_live.wav" --snapshots "$tmp/snap_esc" > "$tmp/enroll.log" 2>&1 &
enroll_pid=$!
wait_log "take 1 of 2: neutral (space to start)" 10
sleep 0.5
key space
for _ in $(seq 150); do [ -s "$tmp/snap_esc/enroll_neutral_review.png" ] && break; sleep 0.1; done
sleep 0.5
key space  # the review: space does nothing there
key Return
wait_log "take 2 of 2: happy" 10
sleep 0.5
key Escape
# stopped WHAT REASON: enroll ended with exit 1, saying "stopped (REASON)".
stopped() {
  local rc=0
  wait "$enroll_pid" || rc=$?
  enroll_pid=""
  grep -qF "stopped ($2)" "$tmp/enroll.log" || fail "$1: '$(tail -1 "$tmp/enroll.log")'"
  [ $rc = 1 ] || fail "$1: exit $rc, not 1"
}
stopped Esc Esc
[ -s "$tmp/esc/takes/neutral/video.mkv" ] || fail "Esc: the accepted take is gone"
echo "Esc: exit 1, '$(grep -o 'stopped (Esc).*' "$tmp/enroll.log")'"

# Closing the enrolment window stops it as Esc does.
"$mf" enroll --out "$tmp/closed" --expressions neutral,happy --camera-file "$fx/crema1001_neu.mp4,$fx/crema1001_hap.mp4" \
  --mic-file "$tmp/neu_live.wav,$tmp/hap_live.wav" > "$tmp/enroll.log" 2>&1 &
enroll_pid=$!
wait_log "take 1 of 2: neutral (space to start)" 10
id=$(window_id "moodflow enroll")
[ -n "$id" ] || fail "no enrolment window to close"
python3 tests/train/wm_close.py "$id"
stopped "closing the window" "the window was closed"
echo "closing the enrolment window: exit 1, '$(grep -o 'stopped (the window was closed)' "$tmp/enroll.log")'"

# The preview window of the live graph: puppet CSV starts webcam_puppet.toml with its camera looped for 60 s, and
# ends_cleanly CSV WHAT LOGLINE requires that what was done to its window ended the run as Ctrl-C does: exit 0
# within 10 s, the reason in the log, the CSV flushed whole.
puppet() {
  "$mf" run graphs/webcam_puppet.toml --set cam.type=video_file --set "cam.path=$fx/crema1001_hap.mp4" --set cam.width=0 \
    --set cam.height=0 --set cam.loop=true --set cam.duration=60 --set mic.type=audio_file --set "mic.path=$tmp/hap.wav" \
    --set vmc.port=$((39600 + RANDOM % 300)) --set monitor.port=0 --set "csv.path=$1" --set preview.height=360 > "$tmp/preview.log" 2>&1 &
  run_pid=$!
  pid=$(window_id preview)
  [ -n "$pid" ] || { cat "$tmp/preview.log" "$tmp/xvfb.log"; fail "the preview window did not open"; }
  sleep 2
}
running() { [ -r "/proc/$1/stat" ] && [ "$(awk '{print $3}' "/proc/$1/stat" 2> /dev/null)" != Z ]; }  # not yet exited
ends_cleanly() {
  for _ in $(seq 100); do running "$run_pid" || break; sleep 0.1; done
  if running "$run_pid"; then
    cat "$tmp/preview.log"
    # Where it is stuck, for the report (gdb when installed).
    command -v gdb > /dev/null && gdb -p "$run_pid" -batch -ex "thread apply all bt" 2> /dev/null | grep -E "^Thread|^#" | head -80
    fail "$2: the run still goes 10 s later"
  fi
  local rc=0
  wait "$run_pid" || rc=$?
  [ $rc = 0 ] || { cat "$tmp/preview.log"; fail "$2: exit $rc, not 0"; }
  grep -qF "$3" "$tmp/preview.log" || { cat "$tmp/preview.log"; fail "$2: the run did not say why it stopped"; }
  python3 - "$1" "$2" <<'EOF' || fail "$2: the CSV is not whole"
import csv, sys
rows = list(csv.reader(open(sys.argv[1])))
assert len(rows) > 30, f"{len(rows) - 1} rows"
assert all(len(r) == len(rows[0]) for r in rows), "a row is cut short"
print(f"{sys.argv[2]}: exit 0 within 10 s, {len(rows) - 1} CSV rows, every one whole")
EOF
}
puppet "$tmp/p.csv"
# The preview's canvas: the camera's image scaled to 360 rows, then the face and the panel, 360 square each.
want="$((w_video * 360 / h_video / 2 * 2 + 720))x360"
[ "$(size "$pid")" = "$want" ] || fail "the preview window is $(size "$pid"), its canvas $want"
shot "$pid" "$tmp/shot_preview.png"
s=$(spread "$tmp/shot_preview.png")
echo "preview window: $want on the screen, gray spread $s"
python3 -c "import sys; sys.exit(not $s > 20)" || fail "the preview window is blank (spread $s)"
xdotool windowfocus --sync "$pid" key q
ends_cleanly "$tmp/p.csv" "q in the preview window" "q in the window: stopping the run"
# Closed (highgui would otherwise draw it again on the next frame).
puppet "$tmp/c.csv"
python3 tests/train/wm_close.py "$pid"
ends_cleanly "$tmp/c.csv" "closing the preview window" "the window was closed: stopping the run"

if [ -n "${MOODFLOW_SHOTS:-}" ]; then
  mkdir -p "$MOODFLOW_SHOTS"
  cp "$tmp"/shot_*.png "$MOODFLOW_SHOTS/"
fi
echo "PASS"
