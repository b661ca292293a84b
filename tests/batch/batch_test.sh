#!/usr/bin/env bash
# `moodflow batch` end to end on the shipped takes (always runs): a performer trained from them, then
# graphs/batch_track.toml over the takes plus a corrupt one. Checked with independent readers (Python's csv module for
# batch.csv, ffprobe for the frame counts): every take done has a CSV row and a BVH frame per video frame and equals
# the take run alone with `moodflow run`; the corrupt take fails alone, named; a rerun runs nothing; --retry runs the
# failed take only; --jobs 1 and 2 write the same bytes; one Ctrl-C lets the running take finish and starts no other,
# two stop it; kill -9 leaves the running takes `lost` and a rerun finishes; a timeout fails its take; a LIST's columns
# reach the graph; an unknown argument or a graph without `input` is refused before anything is created; and the
# Kubernetes manifest's pod command, run here for each index, finishes the planned batch.
# Usage: batch_test.sh MOODFLOW
set -uo pipefail
mf=$(realpath "$1")
tmp=$(mktemp -d)
trap 'pkill -P $$ 2>/dev/null; rm -rf "$tmp"' EXIT
source tests/product/checks.sh
fx=$PWD/tests/fixtures/performer
g=graphs/batch_track.toml

source tests/batch/batch_checks.sh

train_shipped "$tmp"
P=(--arg "performer=$tmp/performer")

mkdir -p "$tmp/clips"
for e in neu hap ang; do ln -s "$fx/crema1001_$e.mp4" "$tmp/clips/$e.mp4"; done
head -c 60000 /dev/urandom > "$tmp/clips/bad.mp4"
# Takes long enough to be stopped while they run (a shipped take is done in about a second): each looped 8 times.
mkdir -p "$tmp/loops"
for e in neu hap ang; do ffmpeg -v error -stream_loop 7 -i "$fx/crema1001_$e.mp4" -c copy "$tmp/loops/$e.mp4"; done
L=("$tmp/loops/"{neu,hap,ang}.mp4)

# 1. The batch, two at a time: three done, the corrupt take failed and named.
o=$tmp/out
"$mf" batch $g --inputs "$tmp/clips/*.mp4" --out "$o" -j 2 "${P[@]}" > "$tmp/b1.log" 2>&1
rc=$?
[ "$rc" = 1 ] || { cat "$tmp/b1.log"; fail "a batch with a failed take exits $rc, not 1"; }
grep -q "failed: bad" "$tmp/b1.log" || fail "the failed take is not named at the end"
s=$(summary "$o" | sort | tr '\n' ' ')
for e in ang hap neu; do
  n=$(frames_of "$fx/crema1001_$e.mp4")
  [[ " $s" == *" $e:done:0:$n "* ]] || fail "batch.csv: $e is not done with $n frames: $s"
  check_take "$o" $e "$fx/crema1001_$e.mp4"
done
[[ " $s" == *" bad:failed:1:"* ]] || fail "batch.csv: bad is not failed with exit code 1: $s"
[[ "$(error_of "$o" bad)" == *bad.mp4* ]] || fail "the failure does not name the file: $(error_of "$o" bad)"
[ -d "$o/bad.failed" ] && [ ! -d "$o/bad" ] || fail "the failed take's outputs are not in bad.failed/ alone"
no_partials "$o" "batch"
echo "batch: $s"

# 2. Each take equals the same take run alone.
for e in neu ang; do
  "$mf" run $g --arg "input=$fx/crema1001_$e.mp4" --arg "out=$tmp/alone_$e" "${P[@]}" > /dev/null 2>&1 || fail "$e alone"
  cmp -s "$tmp/alone_$e/track.csv" "$o/$e/track.csv" || fail "$e: the batch's track.csv differs from moodflow run's"
  cmp -s "$tmp/alone_$e/head.bvh" "$o/$e/head.bvh" || fail "$e: the batch's head.bvh differs from moodflow run's"
done

# 3. A rerun runs nothing (the done takes' files untouched, the failed take not tried again).
before=$(stat -c '%i %Y' "$o"/{ang,hap,neu}/track.csv "$o/.batch/logs/bad.log" | tr '\n' ' ')
"$mf" batch $g --inputs "$tmp/clips/*.mp4" --out "$o" -j 2 "${P[@]}" > "$tmp/b2.log" 2>&1
rc=$?
[ "$rc" = 1 ] || fail "a rerun with a failed take exits $rc, not 1"
grep -q "0 to run, 3 done already, 1 failed before" "$tmp/b2.log" || { cat "$tmp/b2.log"; fail "the rerun does not skip"; }
[ "$(stat -c '%i %Y' "$o"/{ang,hap,neu}/track.csv "$o/.batch/logs/bad.log" | tr '\n' ' ')" = "$before" ] || fail "the rerun touched a take"

# 4. --retry, the take mended: that take runs, the others stay as they were.
rm "$tmp/clips/bad.mp4"; cp "$fx/crema1001_hap.mp4" "$tmp/clips/bad.mp4"
"$mf" batch $g --inputs "$tmp/clips/*.mp4" --out "$o" --retry "${P[@]}" > "$tmp/b3.log" 2>&1 || { cat "$tmp/b3.log"; fail "--retry"; }
grep -q "1 to run, 3 done already" "$tmp/b3.log" || { cat "$tmp/b3.log"; fail "--retry runs more than the failed take"; }
check_take "$o" bad "$fx/crema1001_hap.mp4"
[ ! -d "$o/bad.failed" ] || fail "bad.failed/ is still there after the take succeeded"
[ "$(summary "$o" | grep -c ':done:0:')" = 4 ] || fail "after --retry, not every take is done: $(summary "$o")"
cmp -s "$o/bad/track.csv" "$o/hap/track.csv" || fail "the same video under two names gives two results"

# 5. One run at a time writes the same bytes as two.
"$mf" batch $g --inputs "$tmp/clips/"{neu,hap,ang}.mp4 --out "$tmp/serial" -j 1 "${P[@]}" > /dev/null 2>&1 || fail "-j 1"
for e in neu hap ang; do cmp -s "$tmp/serial/$e/track.csv" "$o/$e/track.csv" || fail "$e: -j 1 and -j 2 differ"; done

# 6. One Ctrl-C: the running take finishes, no other starts; the summary says so; a rerun finishes the rest.
c=$tmp/ctrlc1
"$mf" batch $g --inputs "${L[@]}" --out "$c" -j 1 "${P[@]}" > "$tmp/c1.log" 2>&1 &
pid=$!
wait_running "$c" 1 || fail "ctrl-c once: no take started"
kill -INT $pid; wait $pid; rc=$?
[ "$rc" = 130 ] || fail "ctrl-c once: exit $rc, not 130"
s=$(summary "$c" | sort | tr '\n' ' ')
[ "$(summary "$c" | grep -c ':done:0:')" = 1 ] && [ "$(summary "$c" | grep -c ':pending:')" = 2 ] || fail "ctrl-c once: $s (1 done, 2 pending expected)"
first=$(summary "$c" | grep ':done:' | cut -d: -f1)
check_take "$c" "$first" "$tmp/loops/$first.mp4"
no_partials "$c" "ctrl-c once"
"$mf" batch $g --inputs "${L[@]}" --out "$c" "${P[@]}" > "$tmp/c1b.log" 2>&1 || fail "ctrl-c once: the rerun"
grep -q "2 to run, 1 done already" "$tmp/c1b.log" || { cat "$tmp/c1b.log"; fail "ctrl-c once: the rerun runs other than the 2 left"; }
echo "ctrl-c once: $s"

# 7. Two: the running takes stop (drained, closed, discarded: interrupted); a rerun finishes them, identical.
c=$tmp/ctrlc2
"$mf" batch $g --inputs "${L[@]}" --out "$c" -j 2 "${P[@]}" > "$tmp/c2.log" 2>&1 &
pid=$!
wait_running "$c" 2 || fail "ctrl-c twice: two takes did not start"
kill -INT $pid; sleep 0.2; kill -INT $pid; wait $pid; rc=$?
[ "$rc" = 130 ] || fail "ctrl-c twice: exit $rc, not 130"
s=$(summary "$c" | sort | tr '\n' ' ')
[ "$(summary "$c" | grep -c ':interrupted:')" = 2 ] && [ "$(summary "$c" | grep -c ':pending:')" = 1 ] || fail "ctrl-c twice: $s (2 interrupted, 1 pending expected)"
for t in $(summary "$c" | grep ':interrupted:' | cut -d: -f1); do [ ! -e "$c/$t" ] || fail "ctrl-c twice: $t has an output folder"; done
no_partials "$c" "ctrl-c twice"
"$mf" batch $g --inputs "${L[@]}" --out "$c" -j 2 "${P[@]}" > /dev/null 2>&1 || fail "ctrl-c twice: the rerun"
for e in neu hap ang; do cmp -s "$c/$e/track.csv" "$tmp/ctrlc1/$e/track.csv" || fail "ctrl-c twice: $e after the rerun differs from the batch stopped once"; done
echo "ctrl-c twice: $s"

# 8. kill -9: the running takes are lost (their runs stop: the parent-death signal), --summarize says so, a rerun ends.
k=$tmp/killed
"$mf" batch $g --inputs "${L[@]}" --out "$k" -j 2 "${P[@]}" > /dev/null 2>&1 &
pid=$!
wait_running "$k" 2 || fail "kill -9: two takes did not start"
kill -9 $pid; wait $pid 2>/dev/null
for _ in $(seq 1 100); do pgrep -f "moodflow run $g --arg input=$tmp/loops" > /dev/null || break; sleep 0.1; done
pgrep -f "moodflow run $g --arg input=$tmp/loops" > /dev/null && fail "kill -9: the runs outlive the batch"
"$mf" batch $g --inputs "${L[@]}" --out "$k" --summarize > "$tmp/k.log" 2>&1
rc=$?
[ "$rc" = 1 ] || fail "kill -9: --summarize exits $rc, not 1"
[ "$(summary "$k" | grep -c ':lost:')" = 2 ] || fail "kill -9: $(summary "$k" | tr '\n' ' ') (2 lost expected)"
"$mf" batch $g --inputs "${L[@]}" --out "$k" -j 2 "${P[@]}" > /dev/null 2>&1 || fail "kill -9: the rerun"
[ "$(summary "$k" | grep -c ':done:0:')" = 3 ] || fail "kill -9: after the rerun: $(summary "$k" | tr '\n' ' ')"
no_partials "$k" "kill -9"

# 9. A timeout fails its take, named.
"$mf" batch $g --inputs "$tmp/clips/neu.mp4" --out "$tmp/timeout" --timeout 0.3 "${P[@]}" > /dev/null 2>&1
[ $? = 1 ] || fail "--timeout: not exit 1"
[[ "$(error_of "$tmp/timeout" neu)" == "timed out after 0.3 s"* ]] || fail "--timeout: $(error_of "$tmp/timeout" neu)"

# 10. A LIST: its columns reach the graph (a performer per take), its `take` column names the folder.
printf 'input,take,performer\n"%s",first_take,%s\n' "$fx/crema1001_ang.mp4" "$tmp/performer" > "$tmp/list.csv"
"$mf" batch $g --inputs "$tmp/list.csv" --out "$tmp/listed" > "$tmp/l.log" 2>&1 || { cat "$tmp/l.log"; fail "a LIST"; }
cmp -s "$tmp/listed/first_take/track.csv" "$o/ang/track.csv" || fail "a LIST: the take's columns did not reach the graph"
printf 'input,take,performer\n"%s",x,/no/such/bundle\n' "$fx/crema1001_ang.mp4" > "$tmp/list2.csv"
"$mf" batch $g --inputs "$tmp/list2.csv" --out "$tmp/listed2" > /dev/null 2>&1
[[ "$(error_of "$tmp/listed2" x)" == *"/no/such/bundle"* ]] || fail "a LIST: a per-take performer that is missing is not named"

# 11. Refused before anything exists: an unknown argument, a graph without `input`, a glob that matches nothing.
"$mf" batch $g --inputs "$tmp/clips/*.mp4" --out "$tmp/refused" --arg bogus=1 > "$tmp/r.log" 2>&1
[ $? = 2 ] && grep -q "no argument 'bogus'" "$tmp/r.log" || { cat "$tmp/r.log"; fail "an unknown argument: not refused with exit 2"; }
"$mf" batch graphs/track_pose.toml --inputs "$tmp/clips/*.mp4" --out "$tmp/refused" > "$tmp/r2.log" 2>&1
[ $? = 2 ] && grep -q "must declare the graph arguments \`input\`" "$tmp/r2.log" || { cat "$tmp/r2.log"; fail "a graph without input: not refused"; }
"$mf" batch $g --inputs "$tmp/clips/*.webm" --out "$tmp/refused" > "$tmp/r3.log" 2>&1
[ $? = 2 ] && grep -q "matches no file" "$tmp/r3.log" || { cat "$tmp/r3.log"; fail "an empty glob: not refused"; }
[ ! -e "$tmp/refused" ] || fail "a refused batch created its output folder"

# 12. Takes of one stem in two folders get the folders' names (--plan: nothing runs).
mkdir -p "$tmp/spk1" "$tmp/spk2"
ln -s "$fx/crema1001_neu.mp4" "$tmp/spk1/take.mp4"; ln -s "$fx/crema1001_hap.mp4" "$tmp/spk2/take.mp4"
"$mf" batch $g --inputs "$tmp/spk*/take.mp4" --out "$tmp/plan" --plan > /dev/null 2>&1 || fail "--plan"
[ "$(cut -d, -f1 "$tmp/plan/.batch/takes.csv" | tr '\n' ' ')" = "take spk1_take spk2_take " ] || fail "names: $(cut -d, -f1 "$tmp/plan/.batch/takes.csv")"
ls -d "$tmp/plan"/spk* > /dev/null 2>&1 && fail "--plan ran a take"

# 13. The Kubernetes manifest's pod command, run here for every index of the Job (its /data paths moved under $tmp):
#     the planned batch ends with every take done, whichever pods had takes.
d=$tmp/data
mkdir -p "$d/takes"
for e in neu hap ang; do ln -s "$fx/crema1001_$e.mp4" "$d/takes/$e.mp4"; done
ln -s "$tmp/performer" "$d/performer"
"$mf" batch $g --inputs "$d/takes/*.mp4" --out "$d/annotated" --arg "performer=$d/performer" --plan > /dev/null 2>&1 || fail "k8s: --plan"
read -r completions cmd < <(python3 -c 'import yaml, sys
job = yaml.safe_load(open(sys.argv[1]))
assert job["kind"] == "Job" and job["spec"]["completionMode"] == "Indexed", job["kind"]
c = job["spec"]["template"]["spec"]["containers"][0]
assert c["command"] == ["sh", "-c"], c["command"]
print(job["spec"]["completions"], c["args"][0])' deploy/k8s/batch-job.yaml)
[[ "$cmd" == *"--chunk \"\${JOB_COMPLETION_INDEX}/$completions\""* ]] || fail "k8s: the pods' chunks are not of the Job's $completions completions: $cmd"
cmd=${cmd//\/data/$d}; cmd=${cmd/exec moodflow /exec $mf }
for i in $(seq 0 $((completions - 1))); do
  JOB_COMPLETION_INDEX=$i sh -c "$cmd" > "$tmp/k8s_$i.log" 2>&1 || { cat "$tmp/k8s_$i.log"; fail "k8s: pod $i exits $?"; }
done
[ "$(summary "$d/annotated" | grep -c ':done:0:')" = 3 ] || fail "k8s: after every pod: $(summary "$d/annotated" | tr '\n' ' ')"
for e in neu hap ang; do cmp -s "$d/annotated/$e/track.csv" "$o/$e/track.csv" || fail "k8s: $e differs from the local batch's"; done

finish_checks batch_test
