# Shared by batch_test.sh and slurm_test.sh (sourced, after tests/product/checks.sh): independent readings of a
# batch's output folder.
# summary DIR: "take:status:exit:frames" per row of DIR/batch.csv, read by Python's csv module.
summary() {
  python3 -c 'import csv, sys
rows = list(csv.DictReader(open(sys.argv[1], newline="")))
assert list(rows[0].keys()) == ["take", "input", "status", "exit_code", "frames", "seconds", "error"], rows[0].keys()
for r in rows: print("%s:%s:%s:%s" % (r["take"], r["status"], r["exit_code"], r["frames"]))' "$1/batch.csv"
}
# error_of DIR TAKE: the summary's error column for TAKE.
error_of() {
  python3 -c 'import csv, sys
print(next(r["error"] for r in csv.DictReader(open(sys.argv[1], newline="")) if r["take"] == sys.argv[2]))' "$1/batch.csv" "$2"
}
# check_take DIR TAKE VIDEO: the take's outputs complete: a CSV row and a BVH frame per video frame (ffprobe).
check_take() {
  local d=$1/$2 n rows
  n=$(frames_of "$3")
  [ -f "$d/track.csv" ] || { fail "$2: no $d/track.csv"; return; }
  rows=$(($(wc -l < "$d/track.csv") - 1))
  [ "$rows" = "$n" ] || fail "$2: $rows CSV rows for $n frames"
  [ "$(bvh_frames "$d/head.bvh")" = "$n" ] || fail "$2: BVH: $(bvh_frames "$d/head.bvh") for $n frames"
  [ "$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["frames"])' "$d/.moodflow-take.json")" = "$n" ] \
    || fail "$2: the manifest's frames are not $n"
}
# wait_running DIR N: until N records say running (at most 20 s).
wait_running() {
  for _ in $(seq 1 200); do
    [ "$(grep -l '"running"' "$1"/.batch/records/*.json 2>/dev/null | wc -l)" -ge "$2" ] && return 0
    sleep 0.1
  done
  return 1
}
no_partials() { ! ls -d "$1"/*.partial-* > /dev/null 2>&1 || fail "$2: partial folders left: $(ls -d "$1"/*.partial-*)"; }
# train_shipped DIR: DIR/performer from the shipped neutral, happy and angry takes (no head motion: batch_track.toml
# has none); the test fails if training does.
train_shipped() {
  local fx=$PWD/tests/fixtures/performer e
  printf 'reference = "neutral"\n' > "$1/training.toml"
  for e in neu:neutral hap:happy ang:angry; do
    printf '[[clip]]\nexpression = "%s"\nvideo = "%s"\n' "${e#*:}" "$fx/crema1001_${e%%:*}.mp4" >> "$1/training.toml"
  done
  "$mf" train "$1/training.toml" --out "$1/performer" > "$1/train.log" 2>&1 || { cat "$1/train.log"; echo "FAIL: training"; exit 1; }
}
