#!/usr/bin/env bash
# The product end to end (issue #9): train a performer on neutral/happy/angry takes, replay each take through
# graphs/replay_file.toml, and check every output: the CSV has one row per input frame (ffprobe's count), the preview
# MP4 has one frame per input frame, the BVH parses with its header's frame count, the glTF validates (Khronos
# validator), and α averaged over the clip peaks on the clip's expression. Then graphs/webcam_puppet.toml
# with its camera and microphone swapped for a recording (--set cam.type=video_file ...) sends VMC to a real OSC
# receiver (liblo's oscdump) that must get one Blend/Apply and one Head bone message per tracked frame, and
# graphs/webcam_puppet_voice.toml (head from the voice, face + head + voice delayed 5.5 s) one Head per frame.
# A check whose tool is missing here (the glTF validator, oscdump) is said, the other checks run, and the test then
# reports skipped (exit 77) instead of passing; a failure still fails.
# Usage: product_test.sh MOODFLOW shipped|crema|mead   (crema and mead read ../shared/data and skip (77) without it)
set -uo pipefail
mf=$(realpath "$1"); set_=$2
data=../shared/data
tmp=$(mktemp -d)
trap 'pkill -f "oscdump -L $port" 2>/dev/null; rm -rf "$tmp"' EXIT
port=$((40000 + $$ % 20000))
source tests/product/checks.sh
case $set_ in
  shipped)
    fx=tests/fixtures/performer
    declare -A video=([neutral]=$fx/crema1001_neu.mp4 [happy]=$fx/crema1001_hap.mp4 [angry]=$fx/crema1001_ang.mp4)
    extra=() ;;
  crema)
    [ -d "$data/crema-d/actor1001" ] || { echo "SKIP: $data/crema-d not here (the shared data is not in a user's clone)"; exit 77; }
    c=$data/crema-d/actor1001
    declare -A video=([neutral]=$c/video/1001_DFA_NEU_XX.flv [happy]=$c/video/1001_DFA_HAP_XX.flv [angry]=$c/video/1001_DFA_ANG_XX.flv)
    extra=() ;;
  mead)
    [ -d "$data/mead/M030" ] || { echo "SKIP: $data/mead not here (the shared data is not in a user's clone)"; exit 77; }
    m=$data/mead/M030/video
    declare -A video=([neutral]=$m/M030_front_neutral_level1_001.mp4 [happy]=$m/M030_front_happy_level3_001.mp4 [angry]=$m/M030_front_angry_level3_001.mp4)
    # MEAD's cropped takes have no sound: head motion from an HDTF talk (speech + its pose).
    extra=(--headmotion "$data/hdtf/wav/Obama_clip1.wav:$data/hdtf/headpose_3dmm/Obama_clip1.csv") ;;
  *) echo "usage: $0 MOODFLOW shipped|crema|mead"; exit 2 ;;
esac
args=()
for e in neutral happy angry; do args+=("$e=${video[$e]}"); done
start=$(date +%s)
if ! bash scripts/train-performer.sh "$mf" "$tmp" "${args[@]}" "${extra[@]}" > "$tmp/train.log" 2>&1; then
  cat "$tmp/train.log"; echo "FAIL: training"; exit 1
fi
echo "trained in $(( $(date +%s) - start )) s"
p=$tmp/performer
# The bundle for the face chain (graphs/soak_replay.toml has only that), and for the graphs with head motion too.
perf=(--arg "performer=$p")
validator=tools/gltf-validator/validate.mjs
if [ ! -d tools/gltf-validator/node_modules/gltf-validator ] || ! command -v node > /dev/null; then
  validator=""
  skip "glTF validation: the Khronos validator is not installed (node and tools/gltf-validator: bash scripts/setup-tools.sh); the other replay checks run"
fi
for e in neutral happy angry; do
  v=${video[$e]}
  speech=$tmp/clips/$e.wav
  [ -f "$speech" ] || speech=$data/hdtf/wav/Obama_clip1.wav
  o=$tmp/replay_$e
  if ! "$mf" run graphs/replay_file.toml --set "video.path=$v" --set "speech.path=$speech" "${perf[@]}" --set "csv.path=$o.csv" \
       --set "gltf.path=$o.glb" --set "bvh.path=$o.bvh" --set "mp4.path=$o.mp4" > "$o.log" 2>&1; then
    cat "$o.log"; fail "$e: replay_file.toml"; continue
  fi
  frames=$(frames_of "$v")
  rows=$(($(wc -l < "$o.csv") - 1))
  [ "$rows" = "$frames" ] || fail "$e: $rows CSV rows for $frames frames"
  pframes=$(frames_of "$o.mp4")
  [ "$pframes" = "$frames" ] || fail "$e: the preview has $pframes frames for $frames"
  bvh_n=$(bvh_frames "$o.bvh")
  [[ "$bvh_n" =~ ^[0-9]+$ ]] && [ "$bvh_n" -gt 0 ] || fail "$e: BVH frames: $bvh_n"
  if [ -n "$validator" ]; then node "$validator" --strict "$o.glb" > "$o.gltf.log" || { cat "$o.gltf.log"; fail "$e: glTF invalid"; }; fi
  # α averaged over the clip's tracked frames: the largest must be the clip's own expression.
  peak=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ /^alpha_/) { col[i] = substr($i, 7) } next }
                  { for (i in col) if ($i != "") { s[col[i]] += $i; n[col[i]]++ } }
                  END { best = ""; for (k in s) if (best == "" || s[k] / n[k] > s[best] / n[best]) best = k;
                        printf "%s", best; for (k in s) printf " %s=%.2f", k, s[k] / n[k]; print "" }' "$o.csv")
  echo "$e: $rows rows, preview $pframes frames, BVH $bvh_n frames; mean alpha: ${peak#* }"
  [ "${peak%% *}" = "$e" ] || fail "$e: alpha peaks on ${peak%% *}"
done
# Looping (issue #8): the happy take looped for 2.5 passes through graphs/soak_replay.toml. video_file marks each
# pass's first frame as a restart and the tracker, the factoring, the NNLS and the blend start again there, so every
# row must equal the single run's row for the same frame of the take, in every column after frame and timestamp.
v=${video[happy]}
n=$(frames_of "$v")
fps=$(ffprobe -v error -select_streams v -show_entries stream=avg_frame_rate -of csv=p=0 "$v")
dur=$(awk -v n="$n" -v r="$fps" 'BEGIN { split(r, f, "/"); printf "%.3f", 2.5 * n * f[2] / f[1] }')
if "$mf" run graphs/soak_replay.toml --set "video.path=$v" --set video.loop=false --set video.duration=0 "${perf[@]}" \
     --set "csv.path=$tmp/single.csv" > "$tmp/single.log" 2>&1 &&
   "$mf" run graphs/soak_replay.toml --set "video.path=$v" --set "video.duration=$dur" "${perf[@]}" \
     --set "csv.path=$tmp/looped.csv" > "$tmp/looped.log" 2>&1; then
  loopcheck=$(/usr/bin/python3 - "$tmp/single.csv" "$tmp/looped.csv" "$n" <<'PY'
import csv, sys
single = list(csv.reader(open(sys.argv[1])))
looped = list(csv.reader(open(sys.argv[2])))
n = int(sys.argv[3])
assert single[0] == looped[0], "different columns"
single, looped = single[1:], looped[1:]
first = 2  # after frame and timestamp
bad = [i for i, r in enumerate(looped) if r[first:] != single[i % n][first:]]
frames_ok = all(int(r[0]) == i for i, r in enumerate(looped))
print(len(single), len(looped), len(bad), bad[0] if bad else -1, int(frames_ok))
PY
)
  read -r srows lrows nbad firstbad framesok <<< "$loopcheck"
  echo "loop: single run $srows rows, looped $lrows rows ($(awk -v a="$lrows" -v b="$n" 'BEGIN { printf "%.1f", a / b }') passes), $nbad rows differ from the single run's"
  [ "$srows" = "$n" ] || fail "loop: the single run wrote $srows rows for $n frames"
  [ "$lrows" -gt $((2 * n)) ] || fail "loop: $lrows rows for 2.5 passes of $n frames"
  [ "$framesok" = 1 ] || fail "loop: frame numbers are not 0..$((lrows - 1))"
  [ "$nbad" = 0 ] || fail "loop: $nbad rows differ from the single run (the first: row $firstbad, frame $((firstbad % n)) of the pass)"
else
  cat "$tmp/single.log" "$tmp/looped.log"; fail "graphs/soak_replay.toml"
fi
# The live graph, sources swapped for a recording, VMC into oscdump.
if command -v oscdump > /dev/null; then
  oscdump -L "$port" > "$tmp/osc.txt" 2>&1 &
  sleep 0.5
  v=${video[happy]}
  speech=$tmp/clips/happy.wav
  [ -f "$speech" ] || speech=$data/hdtf/wav/Obama_clip1.wav
  # The live graphs' camera and microphone swapped for the take (and its speech), VMC to oscdump.
  swapped=(--set cam.type=video_file --set "cam.path=$v" --set cam.width=0 --set cam.height=0 --set mic.type=audio_file
           --set "mic.path=$speech" --set preview.window=false --set "vmc.port=$port" "${perf[@]}")
  osc_count() { grep -c "$1" "$tmp/osc.txt"; }
  if "$mf" run graphs/webcam_puppet.toml "${swapped[@]}" --set "csv.path=$tmp/live.csv" > "$tmp/live.log" 2>&1; then
    sleep 0.5
    tracked=$(awk -F, 'NR > 1 && $4 == 1' "$tmp/live.csv" | wc -l)
    rows=$(($(wc -l < "$tmp/live.csv") - 1))
    applies=$(osc_count '/VMC/Ext/Blend/Apply')
    heads=$(osc_count '/VMC/Ext/Bone/Pos s.* "Head"')
    vals=$(osc_count '/VMC/Ext/Blend/Val sf "jawOpen"')
    # The live graph tracks with 7 of the cascade's 15 levels against a bundle trained with all 15: α still peaks on
    # the take's expression.
    live_peak=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ /^alpha_/) { col[i] = substr($i, 7) } next }
                         { for (i in col) if ($i != "") { s[col[i]] += $i; n[col[i]]++ } }
                         END { best = ""; for (k in s) if (best == "" || s[k] / n[k] > s[best] / n[best]) best = k; printf "%s %.2f", best, s[best] / n[best] }' "$tmp/live.csv")
    echo "webcam_puppet (swapped sources): $rows frames, $tracked tracked, mean alpha peaks on ${live_peak}; VMC received: $applies Apply, $vals jawOpen, $heads Head"
    [ "${live_peak%% *}" = happy ] || fail "live: alpha peaks on ${live_peak%% *}, not happy"
    [ "$applies" = "$rows" ] || fail "VMC: $applies Blend/Apply for $rows frames"
    [ "$vals" = "$rows" ] || fail "VMC: $vals jawOpen values for $rows frames"
    [ "$heads" = "$tracked" ] || fail "VMC: $heads Head bones for $tracked tracked frames"
  else
    cat "$tmp/live.log"; fail "webcam_puppet.toml with swapped sources"
  fi
  # The voice-driven head with face, head and voice delayed together (webcam_puppet_voice.toml): every tracked frame
  # goes out with its synthesised head, each 5.5 s after capture (vmc_sender's count), and the voice is played with
  # the same delay to a fake ALSA speaker (the `file` plugin over `null`, as in portaudio_test): 5.5 s of silence,
  # then every sample of the take's speech. Only where the take has its own speech (MEAD's is a 30 s HDTF talk).
  if [ "$speech" = "$tmp/clips/happy.wav" ]; then
    alsa=$(fake_speaker "$tmp/alsa")
    before_apply=$(osc_count '/VMC/Ext/Blend/Apply'); before_head=$(osc_count '/VMC/Ext/Bone/Pos s.* "Head"')
    if ALSA_CONFIG_PATH=$alsa "$mf" run graphs/webcam_puppet_voice.toml "${swapped[@]}" --set "csv.path=$tmp/voice.csv" > "$tmp/voice.log" 2>&1; then
      sleep 0.5
      rows=$(($(wc -l < "$tmp/voice.csv") - 1))
      tracked=$(awk -F, 'NR > 1 && $4 == 1' "$tmp/voice.csv" | wc -l)
      applies=$(($(osc_count '/VMC/Ext/Blend/Apply') - before_apply))
      heads=$(($(osc_count '/VMC/Ext/Bone/Pos s.* "Head"') - before_head))
      read -r sent late worst <<< "$(vmc_delay_summary "$tmp/voice.log")"
      voice=$(/usr/bin/python3 - "$speech" "$tmp/alsa/speaker.f32" 5.5 <<'PY'
import array, sys, wave
w = wave.open(sys.argv[1])
assert w.getsampwidth() == 2 and w.getnchannels() == 1, "expected 16-bit mono"
rate = w.getframerate()
pcm = array.array("h", w.readframes(w.getnframes()))
played = array.array("f", open(sys.argv[2], "rb").read())
d = round(float(sys.argv[3]) * rate)
silent = all(v == 0.0 for v in played[:d])
body = played[d:d + len(pcm)]
exact = len(body) == len(pcm) and all(abs(a - b / 32768.0) < 1e-6 for a, b in zip(body, pcm))
print(rate, len(played), d, len(pcm), int(silent), int(exact))
PY
)
      read -r vrate vplayed vdelay vlen vsilent vexact <<< "$voice"
      echo "webcam_puppet_voice (swapped sources): $rows frames, $tracked tracked; VMC received: $applies Apply, $heads Head; vmc_sender: ${sent:-?} frames sent 5.5 s after capture, ${late:-?} later (worst ${worst:-?} s); voice: $vplayed samples played at $vrate Hz, the first $vdelay silent: $vsilent, then the take's $vlen exactly: $vexact"
      [ "$applies" = "$rows" ] || fail "voice graph: $applies Blend/Apply for $rows frames"
      [ "$heads" = "$tracked" ] || fail "voice graph: $heads Head bones for $tracked tracked frames (each waits for its synthesised head)"
      [ "${sent:-}" = "$rows" ] || fail "voice graph: vmc_sender delayed ${sent:-no} frames of $rows"
      [ "${late:-}" = 0 ] || fail "voice graph: ${late:-?} frames came later than the 5.5 s delay"
      [ "${vsilent:-0}" = 1 ] && [ "${vexact:-0}" = 1 ] || fail "voice graph: the speaker did not get 5.5 s of silence and then the speech ($voice)"
    else
      cat "$tmp/voice.log"; fail "webcam_puppet_voice.toml with swapped sources"
    fi
    # Ctrl-C while frames are held for their delay: the run ends at once (exit 130, well within the 5.5 s), every
    # frame vmc_sender took is sent (the held ones at the stop), and the voice's delay line is dropped, not played out.
    before_apply=$(osc_count '/VMC/Ext/Blend/Apply')
    ALSA_CONFIG_PATH=$alsa "$mf" run graphs/webcam_puppet_voice.toml "${swapped[@]}" --set "csv.path=$tmp/voice_int.csv" > "$tmp/voice_int.log" 2>&1 &
    pid=$!
    # Interrupt once the CSV's first 30 rows are on disk (its first flush): those frames are held for 5.5 s by then.
    for _ in $(seq 100); do [ -f "$tmp/voice_int.csv" ] && [ "$(wc -l < "$tmp/voice_int.csv")" -gt 30 ] && break; sleep 0.1; done
    t0=$(date +%s.%N); kill -INT $pid; wait $pid; rc=$?; t1=$(date +%s.%N)
    sleep 0.5
    rows=$(($(wc -l < "$tmp/voice_int.csv") - 1))
    applies=$(($(osc_count '/VMC/Ext/Blend/Apply') - before_apply))
    took=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')
    read -r sent _ <<< "$(vmc_delay_summary "$tmp/voice_int.log")"
    echo "webcam_puppet_voice, SIGINT after the first 30 frames: exit $rc after $took s; $rows CSV rows, vmc_sender took ${sent:-?} frames, $applies Apply received"
    [ "$rc" = 130 ] || { tail -5 "$tmp/voice_int.log"; fail "voice graph SIGINT: exit $rc, expected 130"; }
    awk -v t="$took" 'BEGIN { exit !(t < 2.0) }' || fail "voice graph SIGINT: took $took s to stop (the 5.5 s delay waited out?)"
    # Every frame vmc_sender had taken was sent, the held ones at the stop (frames still upstream at the stop, waiting
    # in pose_select for their head, are not: the CSV, which is not delayed, may have a few more).
    [ "${sent:-0}" -gt 0 ] && [ "$applies" = "$sent" ] || fail "voice graph SIGINT: $applies Blend/Apply received for ${sent:-no} frames taken"
  else
    echo "webcam_puppet_voice: not run on the $set_ takes (they have no speech of their own to delay and play)"
  fi
else
  skip "the live graphs over VMC (webcam_puppet, webcam_puppet_voice, its Ctrl-C): oscdump is not installed (Debian liblo-tools)"
fi
# moodflow animate (paper §6): the neutral take retimed onto the angry take's speech, made happy. Every output is on
# the new speech's time base: one CSV row and one preview frame per 1/30 s of it, the BVH as many frames, the glTF
# valid; a missing file or a bundle without a model is refused (exit 2) and a run that fails inside the graph (a
# corrupt rig) leaves no output folder and no partial one.
if [ "$set_" != mead ]; then
  a=$tmp/animate
  speech_new=${video[angry]}
  if "$mf" animate --performer "$p" --take "${video[neutral]}" --speech "$speech_new" --expression happy --out "$a" > "$tmp/animate.log" 2>&1; then
    # The new speech's length by decoding it (FLV declares no stream duration): 16-bit mono samples at 16 kHz.
    dur=$(ffmpeg -v error -i "$speech_new" -map 0:a:0 -f s16le -ac 1 -ar 16000 - | wc -c | awk '{ printf "%.6f", $1 / 32000 }')
    want=$(awk -v d="$dur" 'BEGIN { printf "%d", d * 30 + 1e-6 }')
    rows=$(($(wc -l < "$a/animation.csv") - 1))
    pframes=$(frames_of "$a/preview.mp4")
    bframes=$(bvh_frames "$a/head.bvh")
    echo "animate: ${dur} s of new speech -> $rows CSV rows (want $want), $pframes preview frames, $bframes BVH frames; $(grep 'alignment cost' "$a/summary.txt")"
    [ "$rows" = "$want" ] || fail "animate: $rows CSV rows for $dur s at 30 fps (want $want)"
    [ "$pframes" = "$rows" ] || fail "animate: $pframes preview frames for $rows rows"
    [[ "$bframes" =~ ^[0-9]+$ ]] && [ "$bframes" -ge $((want - 2)) ] && [ "$bframes" -le $((want + 2)) ] || fail "animate: BVH frames: $bframes (want $want ± 2)"
    for f in animation.glb timing.csv summary.txt; do [ -s "$a/$f" ] || fail "animate: no $f"; done
    acodec=$(ffprobe -v error -select_streams a:0 -show_entries stream=codec_name -of csv=p=0 "$a/preview.mp4")
    adur=$(ffprobe -v error -select_streams a:0 -show_entries stream=duration -of csv=p=0 "$a/preview.mp4")
    vdur=$(ffprobe -v error -select_streams v:0 -show_entries stream=duration -of csv=p=0 "$a/preview.mp4")
    echo "animate preview: ${acodec:-no} sound, ${adur:-?} s against ${vdur:-?} s of video"
    [ "$acodec" = aac ] && awk -v a="${adur:-0}" -v v="${vdur:-0}" 'BEGIN { exit !(a - v < 0.034 && v - a < 0.034) }' || fail "animate: the preview's sound (${acodec:-none}, ${adur:-?} s) against ${vdur:-?} s of video"
    if [ -n "$validator" ]; then node "$validator" --strict "$a/animation.glb" > "$tmp/animate_gltf.log" 2>&1 || { cat "$tmp/animate_gltf.log"; fail "animate: animation.glb does not validate"; }; fi
  else
    cat "$tmp/animate.log"; fail "moodflow animate"
  fi
  "$mf" animate --performer "$p" --take "${video[neutral]}" --speech "$tmp/no_such.wav" --expression happy --out "$tmp/anim_missing" > "$tmp/anim_missing.log" 2>&1
  rc=$?
  [ "$rc" = 2 ] && grep -q "no_such.wav: no such file" "$tmp/anim_missing.log" && [ ! -e "$tmp/anim_missing" ] || { cat "$tmp/anim_missing.log"; fail "animate with a missing speech file: exit $rc"; }
  mkdir -p "$tmp/facebundle" && cp -r "$p"/. "$tmp/facebundle" && awk '/^\[/ { skip = ($0 == "[headmotion]") } !skip' "$p/performer.toml" > "$tmp/facebundle/performer.toml"
  "$mf" animate --performer "$tmp/facebundle" --take "${video[neutral]}" --speech "$speech_new" --out "$tmp/anim_nohm" > "$tmp/anim_nohm.log" 2>&1
  rc=$?
  [ "$rc" = 2 ] && grep -q "has no \[headmotion\] (" "$tmp/anim_nohm.log" && [ ! -e "$tmp/anim_nohm" ] || { cat "$tmp/anim_nohm.log"; fail "animate with a bundle without [headmotion]: exit $rc"; }
  head -c 2000 /dev/urandom > "$tmp/broken.glb"
  "$mf" animate --performer "$p" --take "${video[neutral]}" --speech "$speech_new" --rig "$tmp/broken.glb" --out "$tmp/anim_broken" > "$tmp/anim_broken.log" 2>&1
  rc=$?
  left=$(ls -d "$tmp"/anim_broken "$tmp"/anim_broken.partial-* 2>/dev/null | wc -l)
  echo "animate refusals: missing speech exit 2, bundle without [headmotion] exit 2, corrupt rig exit $rc with $left folders left"
  [ "$rc" = 1 ] && [ "$left" = 0 ] || { tail -3 "$tmp/anim_broken.log"; fail "animate with a corrupt rig: exit $rc, $left output folders left"; }
  if [ -d "$data/grid" ]; then
    "$mf" animate --performer "$p" --take "${video[neutral]}" --speech "$data/grid/bbaf2n.mpg" --out "$tmp/anim_other" > "$tmp/anim_other.log" 2>&1
    grep -q "most likely not the take's text" "$tmp/anim_other.log" || { cat "$tmp/anim_other.log"; fail "animate onto another text: no warning"; }
  fi
fi
# Nods and shakes from the words: graphs/head_motion_keywords.toml on speech that says them (espeak-ng), with this
# bundle's head-motion database: it runs to the end, the spotter reports words, and the BVH has a pose per 1/30 s.
if [ "$set_" = shipped ] && command -v espeak-ng > /dev/null; then
  espeak-ng -v en-us -s 150 -w "$tmp/words.wav" "Yes, I think that is right. No, I would never do that. Yeah, exactly." 2> /dev/null
  "$mf" run graphs/head_motion_keywords.toml --arg "performer=$p" --set "speech.path=$tmp/words.wav" --set "poses.path=$tmp/words.bvh" \
    --report "$tmp/words.json" > "$tmp/words.log" 2>&1 || { cat "$tmp/words.log"; fail "head_motion_keywords.toml"; }
  spotted=$(python3 -c 'import json,sys; print(next(n["emitted"] for n in json.load(open(sys.argv[1]))["nodes"] if n["id"] == "words"))' "$tmp/words.json")
  dur=$(ffprobe -v error -show_entries format=duration -of csv=p=0 "$tmp/words.wav")
  bframes=$(awk '/^Frames:/ { print $2 }' "$tmp/words.bvh")
  echo "keywords: $spotted spotted in ${dur} s of espeak-ng speech; $bframes poses"
  [ "${spotted:-0}" -ge 2 ] || fail "head_motion_keywords: ${spotted:-no} keywords spotted"
  awk -v f="${bframes:-0}" -v d="$dur" 'BEGIN { exit !(f >= 30 * d - 45 && f <= 30 * d + 2) }' || fail "head_motion_keywords: $bframes poses for $dur s"
fi
# The viewer and the live monitor in a real browser (tests/web/web_checks.sh): the happy take's replay, and the live
# graph with its monitor through a restart.
if [ "$set_" = shipped ]; then
  source tests/web/web_checks.sh
  speech=$tmp/clips/happy.wav
  [ -f "$speech" ] || speech=$data/hdtf/wav/Obama_clip1.wav
  web_checks "$mf" "$p" "$tmp/replay_happy.glb" "$tmp/replay_happy.csv" "$speech" "${video[happy]}" "$port"
fi
finish_checks "product end to end ($set_)"
