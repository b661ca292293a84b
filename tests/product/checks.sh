# Shared by product_test.sh and fault_test.sh (sourced): their pass/fail/skip bookkeeping, and independent readings
# of the product's outputs.
# fail MESSAGE / skip MESSAGE: a failed check, or a check that cannot run here (its tool or mount is missing).
fails=0
skipped=()
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
skip() { echo "SKIP: $*"; skipped+=("$*"); }
# finish_checks WHAT: exit 1 on any failure; 77 (CTest's skip) when every check that ran passed but some could not
# run, naming them; else says all passed. Never a pass with a check left out.
finish_checks() {
  [ "$fails" = 0 ] || exit 1
  if [ ${#skipped[@]} -gt 0 ]; then
    echo "$1: every check that ran passed; not run here (so reported as skipped):"
    printf '  %s\n' "${skipped[@]}"
    exit 77
  fi
  echo "$1: all checks passed"
}
# frames_of FILE: the video frames ffprobe decodes (empty when it cannot read the file).
frames_of() { ffprobe -v error -count_frames -select_streams v -show_entries stream=nb_read_frames -of csv=p=0 "$1" 2>/dev/null; }
# bvh_frames FILE: the frame count when the header's 'Frames:' equals the motion rows (and is > 0), else a message.
bvh_frames() {
  awk '/^Frames:/ { n = $2 } /^Frame Time:/ { body = 1; next } body && NF == 6 { r++ }
       END { print (n == r && n > 0 ? n : "header " n " rows " r) }' "$1"
}
# fake_speaker DIR: writes DIR/asound.conf, an ALSA configuration (for ALSA_CONFIG_PATH) whose default playback device
# writes what it plays, raw float32, to DIR/speaker.f32 (the `file` plugin over `null`, as FakeAlsa in
# tests/io/portaudio_test.cpp); prints the configuration's path.
fake_speaker() {
  mkdir -p "$1"
  printf 'pcm.moodflow_speaker { type file slave.pcm { type null } file "%s" format "raw" }\npcm.!default { type plug slave.pcm "moodflow_speaker" }\n' \
    "$1/speaker.f32" > "$1/asound.conf"
  echo "$1/asound.conf"
}
# vmc_delay_summary LOG: "SENT LATE WORST" from a delayed vmc_sender's close-time line; empty when there is none.
vmc_delay_summary() {
  sed -nE "s/.*node '[^']*' \(vmc_sender\): ([0-9]+) frames sent [0-9.]+ s after capture; ([0-9]+) arrived later than that \(worst ([0-9.]+) s late\)/\1 \2 \3/p" "$1"
}
