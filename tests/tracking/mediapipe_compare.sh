#!/usr/bin/env bash
# moodflow's pupils, blinks and jaw against MediaPipe Face Mesh (with iris) on every shared clip that the peer ran on
# (../shared/data/peers/mediapipe: CREMA-D actor 1001's six, MEAD M030's eight), in both modes:
#   geometric: graphs/replay_file.toml without a performer (face_channels from the landmarks alone);
#   trained:   the same graph with a bundle per actor, trained here on four of its clips (neutral, happy, angry, sad),
#              so the others are held out (the table marks them).
# Asserts the figures docs/tracking.md#compared-with-mediapipe states (mediapipe_compare.py --check) and writes the
# tables to OUT.md when given. Skips (exit 77, said) without ../shared/data.
# Usage: tests/tracking/mediapipe_compare.sh MOODFLOW [OUT.md]
set -euo pipefail
mf=$(realpath "$1"); md=${2:-}
cd "$(dirname "$0")/../.."
data=../shared/data
peer=$data/peers/mediapipe
if [ ! -d "$peer" ] || [ ! -d "$data/crema-d/actor1001/video" ] || [ ! -d "$data/mead/M030/video" ]; then
  echo "SKIP: ../shared/data (the clips and the MediaPipe peer's results) is not here"; exit 77
fi
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
crema=$data/crema-d/actor1001/video mead=$data/mead/M030/video
bash scripts/train-performer.sh "$mf" "$tmp/t1001" neutral=$crema/1001_DFA_NEU_XX.flv happy=$crema/1001_DFA_HAP_XX.flv \
  angry=$crema/1001_DFA_ANG_XX.flv sad=$crema/1001_DFA_SAD_XX.flv > "$tmp/train1001.log" 2>&1 || { cat "$tmp/train1001.log"; exit 1; }
bash scripts/train-performer.sh "$mf" "$tmp/tM030" neutral=$mead/M030_front_neutral_level1_001.mp4 \
  happy=$mead/M030_front_happy_level3_001.mp4 angry=$mead/M030_front_angry_level3_001.mp4 \
  sad=$mead/M030_front_sad_level3_001.mp4 > "$tmp/trainM030.log" 2>&1 || { cat "$tmp/trainM030.log"; exit 1; }
# Only the tracker and the channels: no preview, video, glTF or head motion.
quiet=(--set preview.when=false --set mp4.when=false --set gltf.when=false --set speech.when=false
       --set pitch.when=false --set motion.when=false --set bvh.when=false)
geo=() trained=()
for v in "$crema"/*.flv "$mead"/*.mp4; do
  n=$(basename "${v%.*}")
  [ -f "$peer/$n.csv" ] || continue
  case $n in 1001_*) bundle=$tmp/t1001/performer ;; *) bundle=$tmp/tM030/performer ;; esac
  case $n in *_NEU_*|*_HAP_*|*_ANG_*|*_SAD_*|*neutral*|*happy*|*angry*|*_sad_*) held="" ;; *) held=" (held out)" ;; esac
  for mode in geometric trained; do
    args=("${quiet[@]}" --arg "video=$v" --arg "out=$tmp/$mode/$n")
    [ $mode = trained ] && args+=(--arg "performer=$bundle")
    "$mf" run graphs/replay_file.toml "${args[@]}" > "$tmp/$n.$mode.log" 2>&1 || { cat "$tmp/$n.$mode.log"; exit 1; }
  done
  geo+=("$n=$tmp/geometric/$n/replay.csv:$peer/$n.csv")
  trained+=("$n$held=$tmp/trained/$n/replay.csv:$peer/$n.csv")
done
rc=0
echo "## geometric (no performer)"
python3 tests/tracking/mediapipe_compare.py --check geometric ${md:+--markdown "$tmp/geo.md"} "${geo[@]}" || rc=1
echo "## trained (a bundle per actor)"
python3 tests/tracking/mediapipe_compare.py --check trained ${md:+--markdown "$tmp/trained.md"} "${trained[@]}" || rc=1
if [ -n "$md" ]; then
  { echo "Geometric channels (no performer):"; echo; cat "$tmp/geo.md"; echo
    echo "Trained (a bundle per actor from its neutral, happy, angry and sad clips):"; echo; cat "$tmp/trained.md"; } > "$md"
fi
exit $rc
