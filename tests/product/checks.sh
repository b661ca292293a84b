# Shared by product_test.sh and fault_test.sh (sourced): independent readings of the product's outputs.
# frames_of FILE: the video frames ffprobe decodes (empty when it cannot read the file).
frames_of() { ffprobe -v error -count_frames -select_streams v -show_entries stream=nb_read_frames -of csv=p=0 "$1" 2>/dev/null; }
# bvh_frames FILE: the frame count when the header's 'Frames:' equals the motion rows (and is > 0), else a message.
bvh_frames() {
  awk '/^Frames:/ { n = $2 } /^Frame Time:/ { body = 1; next } body && NF == 6 { r++ }
       END { print (n == r && n > 0 ? n : "header " n " rows " r) }' "$1"
}
