#!/usr/bin/env bash
# Faults on the product path (issue #8): SIGINT and SIGTERM at random points of a replay, a sink that cannot write
# (/dev/full, a read-only directory), a truncated video, a corrupt bundle, a wrong sample rate, NaN in a landmark
# file, a bundle from another performer (a GRID speaker, tests/fixtures/grid). Each must end with
# the documented exit code (1 error, 2 invalid graph, 128+signal interrupted) and a message naming the file or node,
# and every output written so far must be valid and complete up to the last processed frame: the CSV parses with one
# row per frame (frames 0..n-1), the preview MP4 plays (ffprobe) with as many frames, the BVH's header counts its
# rows, the glTF validates (Khronos validator). A check that cannot run here (no validator, no permission to mount)
# is said, and the test then reports skipped (exit 77) instead of passing; a failure still fails.
# Usage: fault_test.sh MOODFLOW [SEED]
set -uo pipefail
mf=$(realpath "$1"); seed=${2:-$RANDOM}
RANDOM=$seed
echo "seed $seed (rerun with: $0 $1 $seed)"
tmp=$(mktemp -d)
cleanup() { mountpoint -q "$tmp/ro" 2>/dev/null && umount "$tmp/ro"; rm -rf "$tmp"; }
trap cleanup EXIT
fx=tests/fixtures/performer
source tests/product/checks.sh
bash scripts/train-performer.sh "$mf" "$tmp/t" neutral=$fx/crema1001_neu.mp4 happy=$fx/crema1001_hap.mp4 angry=$fx/crema1001_ang.mp4 > "$tmp/train.log" 2>&1 ||
  { cat "$tmp/train.log"; echo "FAIL: training"; exit 1; }
p=$tmp/t/performer
# The bundle for the face chain (graphs/soak_replay.toml has only that), and for the graphs with head motion too.
perf=(--arg "performer=$p")
validator=tools/gltf-validator/validate.mjs
if [ ! -d tools/gltf-validator/node_modules/gltf-validator ] || ! command -v node > /dev/null; then
  validator=""
  skip "glTF validation: the Khronos validator is not installed (node and tools/gltf-validator: bash scripts/setup-tools.sh); the other output checks run"
fi

# Checks the outputs of one replay in $1 (prefix): CSV rows = frames 0..n-1 with a constant field count, the preview
# MP4 with n frames, the BVH consistent, the glTF valid. Sets $frames to n.
check_outputs() {
  local o=$1 what=$2
  local n
  frames=0
  [ -f "$o.csv" ] || { fail "$what: no CSV"; return; }
  n=$(awk -F, 'NR == 1 { nf = NF; next } NF != nf || $1 != NR - 2 { bad = 1 } END { print (bad ? -1 : NR - 1) }' "$o.csv")
  [ "$n" -gt 0 ] 2>/dev/null || { fail "$what: CSV malformed or empty ($n)"; return; }
  local v
  v=$(frames_of "$o.mp4")
  [ "$v" = "$n" ] || fail "$what: the preview MP4 has '$v' frames, the CSV $n rows"
  local b
  b=$(bvh_frames "$o.bvh")
  [[ "$b" =~ ^[0-9]+$ ]] || fail "$what: BVH $b"
  if [ -n "$validator" ]; then node "$validator" --strict "$o.glb" > "$o.val" 2>&1 || { cat "$o.val"; fail "$what: glTF invalid"; }; fi
  frames=$n
}

run_replay() {  # run_replay PREFIX [extra --set ...]: a 6 s looped take at its own pace (paced mode; later --set win); execs
  local o=$1; shift
  exec "$mf" run graphs/replay_file.toml --set mode=paced --set "video.path=$fx/crema1001_hap.mp4" --set video.loop=true --set video.duration=6 \
    --set "speech.path=$tmp/t/clips/happy.wav" "${perf[@]}" --set "csv.path=$o.csv" --set "gltf.path=$o.glb" --set "bvh.path=$o.bvh" \
    --set "mp4.path=$o.mp4" "$@"
}

# 1. Signals at random points: 0-3.5 s (from the seed) after the CSV's first rows are on disk (its first flush), so at
#    least one frame has been processed however slowly the machine starts the run (a fixed delay from the launch was
#    0.3-0.7 s from an empty CSV on a loaded machine). The paced run is 10 s of media here: measured, the first rows
#    appear about 1.7 s of media in (a burst: the source's clock starts while the tracker loads), so it is still going
#    at the signal even if a slow start puts the first rows 6 s in.
for i in 1 2 3 4; do
  sig=INT; want=130
  [ $((i % 2)) = 0 ] && sig=TERM && want=143
  delay=$(awk -v r=$RANDOM 'BEGIN { printf "%.2f", 3.5 * r / 32768 }')
  o=$tmp/sig$i
  run_replay "$o" --set video.duration=10 > "$o.log" 2>&1 &
  pid=$!
  for _ in $(seq 600); do
    [ -f "$o.csv" ] && [ "$(wc -l < "$o.csv")" -gt 1 ] && break
    kill -0 $pid 2>/dev/null || break
    sleep 0.05
  done
  sleep "$delay"
  kill -s $sig $pid
  wait $pid; rc=$?
  what="SIG$sig $delay s after the first CSV rows"
  [ "$rc" = "$want" ] || { tail -5 "$o.log"; fail "$what: exit $rc, expected $want"; continue; }
  before=$fails
  check_outputs "$o" "$what"
  [ "$fails" = "$before" ] && echo "$what: exit $rc, $frames frames, every output valid"
done

# 2. A sink that cannot write: /dev/full. The run fails (exit 1) naming the file; the other outputs stay valid.
o=$tmp/full
(run_replay "$o" --set mode=replay --set csv.path=/dev/full) > "$o.log" 2>&1; rc=$?
if [ "$rc" = 1 ] && grep -q "/dev/full: write failed" "$o.log"; then
  echo "/dev/full: exit 1, '$(grep -m1 -o '/dev/full: write failed[^;]*' "$o.log")'"
  [ "$(frames_of "$o.mp4")" -gt 0 ] 2>/dev/null || fail "/dev/full: the preview MP4 is not valid"
else
  cat "$o.log"; fail "/dev/full: exit $rc"
fi

# 3. A read-only directory (a read-only bind mount: root ignores file modes). Skipped where mounting is not allowed.
mkdir -p "$tmp/ro"
if mount --bind -o ro "$tmp/ro" "$tmp/ro" 2>/dev/null || { mount --bind "$tmp/ro" "$tmp/ro" 2>/dev/null && mount -o remount,bind,ro "$tmp/ro" 2>/dev/null; }; then
  o=$tmp/rodir
  (run_replay "$o" --set mode=replay --set "bvh.path=$tmp/ro/head.bvh") > "$o.log" 2>&1; rc=$?
  { [ "$rc" = 1 ] && grep -q "$tmp/ro/head.bvh: cannot write" "$o.log"; } || { cat "$o.log"; fail "read-only directory: exit $rc"; }
  [ "$rc" = 1 ] && echo "read-only directory: exit 1, '$(grep -m1 -o "head.bvh: cannot write" "$o.log")'"
  umount "$tmp/ro"
else
  skip "read-only directory: no permission to make a read-only bind mount here (run as root)"
fi

# 4. A video truncated mid-stream (an MP4 with its index first, cut at 60%): the replay ends with a message and the
#    outputs are valid up to the last decoded frame. Cut before its index (the usual MP4), it does not open: exit 1
#    naming the file, nothing written.
ffmpeg -v error -y -i "$fx/crema1001_hap.mp4" -c copy -movflags +faststart "$tmp/fast.mp4"
size=$(stat -c %s "$tmp/fast.mp4")
head -c $((size * 6 / 10)) "$tmp/fast.mp4" > "$tmp/cut.mp4"
head -c $((size * 6 / 10)) "$fx/crema1001_hap.mp4" > "$tmp/cut_noindex.mp4"
for c in cut cut_noindex; do
  o=$tmp/$c
  "$mf" run graphs/replay_file.toml --set "video.path=$tmp/$c.mp4" --set "speech.path=$tmp/t/clips/happy.wav" "${perf[@]}" --set "csv.path=$o.csv" \
    --set "gltf.path=$o.glb" --set "bvh.path=$o.bvh" --set "mp4.path=$o.mp4" > "$o.log" 2>&1; rc=$?
  if [ "$c" = cut_noindex ]; then
    { [ "$rc" = 1 ] && grep -q "$tmp/cut_noindex.mp4: cannot open" "$o.log"; } || { cat "$o.log"; fail "MP4 cut before its index: exit $rc"; }
    [ "$rc" = 1 ] && echo "MP4 cut before its index: exit 1, '$(grep -m1 -o 'cut_noindex.mp4: cannot open[^[]*' "$o.log")'"
  elif [ "$rc" = 0 ] || [ "$rc" = 1 ]; then
    before=$fails
    check_outputs "$o" "truncated video"
    [ "$fails" = "$before" ] && echo "video truncated mid-stream: exit $rc, $frames of 57 frames, outputs valid"
  else
    cat "$o.log"; fail "truncated video: exit $rc"
  fi
done

# 5. A corrupt bundle (the texture PCA cut short): the graph does not start; the message names the file.
cp -r "$p" "$tmp/bad"
truncate -s 1000 "$tmp/bad/face_texture.pca"
"$mf" run graphs/replay_file.toml --arg "performer=$tmp/bad" > "$tmp/bad.log" 2>&1; rc=$?
{ [ "$rc" = 1 ] && grep -q "face_texture.pca" "$tmp/bad.log"; } || { cat "$tmp/bad.log"; fail "corrupt bundle: exit $rc"; }
[ "$rc" = 1 ] && echo "corrupt bundle: exit 1, '$(grep -m1 -o 'face_texture.pca[^;]*' "$tmp/bad.log" | head -c 120)'"

# 6. A wrong sample rate where resampling is off: an error naming the file and both rates.
ffmpeg -v error -y -i "$tmp/t/clips/happy.wav" -ar 44100 "$tmp/44k.wav"
"$mf" run graphs/head_motion.toml --set "speech.path=$tmp/44k.wav" --set speech.resample=false --arg "performer=$p" > "$tmp/rate.log" 2>&1; rc=$?
{ [ "$rc" != 0 ] && grep -q "44100" "$tmp/rate.log"; } || { cat "$tmp/rate.log"; fail "wrong sample rate: exit $rc"; }
[ "$rc" != 0 ] && echo "wrong sample rate: exit $rc, '$(grep -m1 -o '[^ ]*44k.wav.*' "$tmp/rate.log" | head -c 140)'"

# 7. NaN in a landmark file: an error naming file:line, and nothing from the file reaches the CSV after it.
lm=tests/fixtures/landmarks/crema1001_neu_faceapi_rows.csv
awk -F, -v OFS=, 'NR == 6 { $4 = "nan" } { print }' "$lm" > "$tmp/nan.csv"
cat > "$tmp/lm.toml" <<TOML
[[node]]
id = "lm"
type = "landmarks_file"
path = "$tmp/nan.csv"
[[node]]
id = "csv"
type = "csv_writer"
path = "$tmp/lm_out.csv"
in = { face = "lm.face" }
TOML
"$mf" run "$tmp/lm.toml" > "$tmp/lm.log" 2>&1; rc=$?
{ [ "$rc" = 1 ] && grep -q "nan.csv:6" "$tmp/lm.log"; } || { cat "$tmp/lm.log"; fail "NaN landmarks: exit $rc"; }
[ "$rc" = 1 ] && echo "NaN in a landmark file: exit 1, '$(grep -m1 -o 'nan.csv:6[^;]*' "$tmp/lm.log" | head -c 120)'"
if [ -f "$tmp/lm_out.csv" ] && grep -qi nan "$tmp/lm_out.csv"; then fail "a NaN reached the CSV"; fi

# 8. A bundle from another performer: somebody else's face (a GRID speaker, from ../shared/data when there) with
#    this performer's bundle. By default the tracker withholds y (the message names the node, the frame and the
#    bundle), so no expression or rig value is made from the wrong face: the CSV has the tracked landmarks and no α.
#    With mismatch = "error" the run stops: exit 1, naming the node and the frame.
other=tests/fixtures/grid/grid_bbaf2n.mp4
if [ -f "$other" ]; then
  "$mf" run graphs/soak_replay.toml --set "video.path=$other" --set video.loop=false --set video.duration=0 "${perf[@]}" \
    --set "csv.path=$tmp/other.csv" > "$tmp/other.log" 2>&1; rc=$?
  tracked=$(awk -F, 'NR > 1 && $4 == 1' "$tmp/other.csv" | wc -l)
  with_alpha=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ /^alpha_/) c = i; next } c && $c != ""' "$tmp/other.csv" | wc -l)
  { [ "$rc" = 0 ] && grep -q "warning: node 'track' (face_tracker): frame 0 (0.000 s): the face does not match the performer in '$p'" "$tmp/other.log"; } ||
    { cat "$tmp/other.log"; fail "another performer: exit $rc"; }
  [ "$tracked" -gt 0 ] && [ "$with_alpha" = 0 ] || fail "another performer: $tracked tracked rows, $with_alpha with alpha (want none)"
  echo "another performer (hold): exit $rc, $tracked frames tracked, $with_alpha with an expression; '$(grep -m1 -o 'the face does not match[^(]*' "$tmp/other.log")'"
  "$mf" run graphs/soak_replay.toml --set "video.path=$other" --set video.loop=false --set video.duration=0 "${perf[@]}" \
    --set track.mismatch=error --set "csv.path=$tmp/other2.csv" > "$tmp/other2.log" 2>&1; rc=$?
  { [ "$rc" = 1 ] && grep -q "node 'track' (face_tracker).*frame 0 (0.000 s): the face does not match the performer" "$tmp/other2.log"; } ||
    { cat "$tmp/other2.log"; fail "another performer, mismatch = error: exit $rc"; }
  [ "$rc" = 1 ] && echo "another performer (error): exit 1, '$(grep -m1 -o "node 'track'.*0.000 s)" "$tmp/other2.log")'"
else
  fail "another performer: $other missing (a shipped fixture)"
fi

finish_checks faults
