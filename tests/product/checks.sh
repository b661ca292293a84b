# Shared by product_test.sh and fault_test.sh (sourced): independent readings of the product's outputs.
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
