#!/usr/bin/env bash
# Trains a performer bundle from clips of the same script in several expressions, with a head-motion database from
# the clips' own speech and tracked head pose: what scripts/demo.sh and tests/product/product_test.sh run.
# Usage: scripts/train-performer.sh MOODFLOW OUT_DIR EXPRESSION=VIDEO[,AUDIO] ... [--headmotion AUDIO:POSE_CSV]...
#   AUDIO defaults to the video's own sound track; a clip without sound adds no head-motion entry.
# Leaves OUT_DIR/training.toml, OUT_DIR/clips/ (16 kHz speech, tracked pose CSVs) and the bundle OUT_DIR/performer.
set -euo pipefail
mf=$1; out=$2; shift 2
mkdir -p "$out/clips"
abs() { case $1 in /*) echo "$1" ;; *) echo "$PWD/$1" ;; esac; }
clips="" motion=""
while [ $# -gt 0 ]; do
  if [ "$1" = "--headmotion" ]; then
    motion+=$(printf '\n[[headmotion]]\naudio = "%s"\npose = "%s"' "$(abs "${2%%:*}")" "$(abs "${2#*:}")")$'\n'
    shift 2
    continue
  fi
  e=${1%%=*}; spec=${1#*=}; video=${spec%%,*}; audio=""
  [ "$spec" != "$video" ] && audio=${spec#*,}
  wav="$out/clips/$e.wav"
  if [ -n "$audio" ]; then
    ffmpeg -v error -y -i "$audio" -ac 1 -ar 16000 "$wav"
  elif ffprobe -v error -select_streams a -show_entries stream=index -of csv=p=0 "$video" | grep -q .; then
    ffmpeg -v error -y -i "$video" -vn -ac 1 -ar 16000 "$wav"
  else
    wav=""
  fi
  clips+=$(printf '\n[[clip]]\nexpression = "%s"\nvideo = "%s"' "$e" "$(abs "$video")")$'\n'
  if [ -n "$wav" ]; then
    clips+=$(printf 'audio = "%s"' "$(abs "$wav")")$'\n'
    # The clip's tracked head pose (OpenFace-style CSV) as a head-motion pose track.
    "$mf" run graphs/track_pose.toml --set "video.path=$video" --set "csv.path=$out/clips/${e}_track.csv" > /dev/null
    awk -F, 'NR == 1 { print "frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz"; next }
             $4 == 1 { print $1 "," $2 "," $8 "," $9 "," $10 "," $5 "," $6 "," $7 }' "$out/clips/${e}_track.csv" > "$out/clips/${e}_pose.csv"
    motion+=$(printf '\n[[headmotion]]\naudio = "%s"\npose = "%s"' "$(abs "$wav")" "$(abs "$out/clips/${e}_pose.csv")")$'\n'
  fi
  shift
done
first=$(grep -m1 '^expression' <<<"$clips" | cut -d'"' -f2)
printf 'reference = "%s"\n%s%s' "$first" "$clips" "$motion" > "$out/training.toml"
"$mf" train "$out/training.toml" --out "$out/performer"
