#!/usr/bin/env bash
# How long graphs/webcam_puppet_voice.toml must delay the avatar and the voice so that every frame's synthesised head
# is ready in time: each HDTF clip through the graph with its camera, microphone and speaker swapped for the clip's
# video, its speech and a fake ALSA speaker (the `file` plugin over `null`), with a performer whose head-motion
# database holds the other six clips (leave-one-out), at each delay given; vmc_sender's summary counts the frames that
# reached it later than `delay`. Real time: about 2 min per delay. Needs ../shared/data.
# Usage: bench/voice_delay.sh [DELAY_S ...]   (default 3.5 4.5 5.5). Writes bench/results/voice_delay.md.
set -euo pipefail
cd "$(dirname "$0")/.."
H=../shared/data/hdtf
[ -d "$H" ] || { echo "SKIP: $H not here (the shared data is not in a user's clone)"; exit 0; }
mf=build/release/apps/moodflow
[ -x "$mf" ] || { cmake --preset release > /dev/null && cmake --build --preset release -j "$(nproc)" --target moodflow > /dev/null; }
delays=("$@"); [ ${#delays[@]} -gt 0 ] || delays=(3.5 4.5 5.5)
fx=tests/fixtures/performer
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
source tests/product/checks.sh
alsa=$(fake_speaker "$tmp")
clips=(Obama_clip1 Obama_clip2 Obama_clip3 andrew_clip_1 feifeili_clip1 feifeili_clip2_short feifeili_clip3)
for c in "${clips[@]}"; do
  args=()
  for o in "${clips[@]}"; do [ "$o" = "$c" ] || args+=(--headmotion "$H/wav/$o.wav:$H/headpose_3dmm/$o.csv"); done
  bash scripts/train-performer.sh "$mf" "$tmp/$c" neutral=$fx/crema1001_neu.mp4 happy=$fx/crema1001_hap.mp4 angry=$fx/crema1001_ang.mp4 "${args[@]}" > "$tmp/$c.train.log" 2>&1
done
mkdir -p bench/results
out=bench/results/voice_delay.md
{ echo "# webcam_puppet_voice.toml: frames later than the delay ($(date -u +%F), leave-one-out on HDTF)"; echo
  printf '| delay (s) |'; for c in "${clips[@]}"; do printf ' %s |' "$c"; done; echo ' all |'
  printf '|---|'; for c in "${clips[@]}"; do printf -- '---|'; done; echo '---|'; } > "$out"
for d in "${delays[@]}"; do
  row="| $d |"; tl=0; tf=0
  for c in "${clips[@]}"; do
    p=$tmp/$c/performer
    ALSA_CONFIG_PATH=$alsa "$mf" run graphs/webcam_puppet_voice.toml --set cam.type=video_file \
      --set "cam.path=$H/video/$c.mp4" --set cam.width=0 --set cam.height=0 --set mic.type=audio_file \
      --set "mic.path=$H/wav/$c.wav" --set preview.window=false --set vmc.port=45999 --arg "performer=$p" \
      --set "vmc.delay=$d" --set "voice.delay=$d" --set "csv.path=$tmp/out.csv" > "$tmp/run.log" 2>&1
    read -r f l w <<< "$(vmc_delay_summary "$tmp/run.log")"
    row+=" $l of $f (worst $w s) |"; tl=$((tl + l)); tf=$((tf + f))
  done
  echo "$row $tl of $tf |" >> "$out"
done
cat "$out"
