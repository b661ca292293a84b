#!/usr/bin/env bash
# `moodflow batch --slurm` on a real one-node Slurm cluster that this test starts on 127.0.0.1 (Debian's munge,
# slurmctld and slurmd; a minimal slurm.conf: proctrack/linuxproc, no cgroups, no accounting). A batch of real clips
# (the shipped takes, and CREMA-D's six takes of actor 1001 where ../shared/data is here), and an unreadable one, runs
# as a job array; every output is checked, the unreadable take fails alone, named; then an array task is cancelled (scancel) while its take runs, the summary says so, and the same
# command resumes the batch to completion. An unknown graph argument submits nothing. Skips (77), saying why, where the
# daemons cannot start (not root, not installed, no loopback).
# Usage: slurm_test.sh MOODFLOW
set -uo pipefail
mf=$(realpath "$1")
source tests/product/checks.sh
source tests/batch/batch_checks.sh
for t in munged slurmctld slurmd sbatch squeue scancel; do
  command -v $t > /dev/null || [ -x /usr/sbin/$t ] || { echo "SKIP: $t is not installed (scripts/install-deps.sh installs Slurm and munge)"; exit 77; }
done
[ "$(id -u)" = 0 ] || { echo "SKIP: the test cluster's daemons run as root here (slurmd must start jobs as their user)"; exit 77; }
export PATH=$PATH:/usr/sbin
tmp=$(mktemp -d)
c=$tmp/cluster
stop_cluster() {
  for p in "$c/slurmd.pid" "$c/slurmctld.pid" "$c/munge/munged.pid"; do [ -f "$p" ] && kill "$(cat "$p")" 2>/dev/null; done
  sleep 0.5
}
trap 'stop_cluster; rm -rf "$tmp"' EXIT

# The cluster: a munge key of its own, ports of its own, every file under $c.
mkdir -p "$c/munge" "$c/state" "$c/spool" "$c/log"
chmod 700 "$c/munge"
head -c 1024 /dev/urandom > "$c/munge/munge.key"; chmod 400 "$c/munge/munge.key"
munged --key-file="$c/munge/munge.key" --socket="$c/munge/munge.socket" --pid-file="$c/munge/munged.pid" \
  --log-file="$c/munge/munged.log" --seed-file="$c/munge/seed" --force 2> "$c/log/munged.err" \
  || { cat "$c/log/munged.err" "$c/munge/munged.log" 2>/dev/null; echo "SKIP: munged does not start here"; exit 77; }
host=$(hostname -s)
port=$((20000 + RANDOM % 20000))
cat > "$c/slurm.conf" <<EOF
ClusterName=moodflowtest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
AuthInfo=socket=$c/munge/munge.socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$c/state
SlurmdSpoolDir=$c/spool
SlurmctldPidFile=$c/slurmctld.pid
SlurmdPidFile=$c/slurmd.pid
SlurmctldLogFile=$c/log/slurmctld.log
SlurmdLogFile=$c/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
SwitchType=switch/none
KillWait=10
MinJobAge=600
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=batch Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$c/slurm.conf
slurmctld -f "$SLURM_CONF" 2> "$c/log/slurmctld.err" && slurmd -f "$SLURM_CONF" 2> "$c/log/slurmd.err" \
  || { cat "$c"/log/*; echo "SKIP: slurmctld or slurmd does not start here: $(grep -h 'error:' "$c"/log/*.log "$c"/log/*.err 2>/dev/null | tail -3 | tr '\n' ' ')"; exit 77; }
up=""
for _ in $(seq 1 100); do
  sinfo -h -o %t 2>/dev/null | grep -q idle && { up=1; break; }
  sleep 0.2
done
[ -n "$up" ] || { sinfo 2>&1; tail -20 "$c"/log/*.log; echo "SKIP: the one-node cluster did not come up"; exit 77; }
echo "cluster up: $(sinfo -h -o '%P %D %c %t')"

# wait_jobs ID...: until none of the jobs is in the queue (at most 300 s).
wait_jobs() {
  local ids=$(IFS=,; echo "$*")
  for _ in $(seq 1 1500); do
    [ -z "$(squeue -h -j "$ids" 2>/dev/null)" ] && return 0
    sleep 0.2
  done
  squeue; return 1
}
# submit LOG ARGS...: moodflow batch --slurm; sets $job (the array) and $sjob (the summary job).
submit() {
  local log=$1; shift
  "$mf" batch "$@" > "$log" 2>&1 || { cat "$log"; fail "submit: moodflow batch --slurm exits $?"; return 1; }
  job=$(sed -n 's/^submitted job array \([0-9]*\).*/\1/p' "$log")
  sjob=$(sed -n 's/.*summary job \([0-9]*\) writes.*/\1/p' "$log")
  [ -n "$job" ] && [ -n "$sjob" ] || { cat "$log"; fail "submit: no job ids"; return 1; }
}

train_shipped "$tmp"
P=(--arg "performer=$tmp/performer")
g=graphs/batch_track.toml
fx=$PWD/tests/fixtures/performer
mkdir -p "$tmp/clips"
for e in neu hap ang; do ln -s "$fx/crema1001_$e.mp4" "$tmp/clips/shipped_$e.mp4"; done
crema=../shared/data/crema-d/actor1001/video
if [ -d "$crema" ]; then
  for f in "$crema"/*.flv; do ln -s "$(realpath "$f")" "$tmp/clips/"; done
else
  echo "note: $crema not here (the shared data is not in a user's clone): the shipped takes only"
fi
n=$(ls "$tmp/clips" | wc -l)

# 1. The whole batch as a job array, two tasks at a time (one CPU each on this node), with an unreadable take.
o=$tmp/out
mkdir -p "$tmp/bad"; head -c 50000 /dev/urandom > "$tmp/bad/unreadable.mp4"
start=$(date +%s.%N)
submit "$tmp/s1.log" $g --inputs "$tmp/clips/*" "$tmp/bad/unreadable.mp4" --out "$o" --slurm --cpus-per-task 1 "${P[@]}" || finish_checks slurm_test
grep -q "^moodflow batch: $((n + 1)) takes in $((n + 1)) array tasks" "$tmp/s1.log" || { cat "$tmp/s1.log"; fail "not one array task per take"; }
wait_jobs "$job" "$sjob" || fail "the array did not end in 300 s"
echo "array $job: $((n + 1)) takes in $(echo "$(date +%s.%N) - $start" | bc) s"
[ "$(summary "$o" | grep -c ':done:0:')" = "$n" ] || fail "after the array: $(summary "$o" | tr '\n' ' ')"
[ "$(summary "$o" | grep -c '^unreadable:failed:1:')" = 1 ] || fail "the unreadable take is not failed alone: $(summary "$o" | tr '\n' ' ')"
[[ "$(error_of "$o" unreadable)" == *unreadable.mp4* ]] || fail "the failure does not name the file: $(error_of "$o" unreadable)"
for f in "$tmp"/clips/*; do t=$(basename "${f%.*}"); check_take "$o" "$t" "$f"; done
no_partials "$o" "array"
grep -q "$((n + 1)) takes: $n done, 1 failed" "$o"/.batch/slurm/*/summary.log || fail "the summary job did not write the summary: $(cat "$o"/.batch/slurm/*/summary.log)"
ls "$o"/.batch/slurm/*/task-*.log > /dev/null || fail "no task logs"
"$mf" run $g --arg "input=$fx/crema1001_hap.mp4" --arg "out=$tmp/alone" "${P[@]}" > /dev/null 2>&1
cmp -s "$tmp/alone/track.csv" "$o/shipped_hap/track.csv" || fail "a take run by Slurm differs from moodflow run's"
# Resubmitting it submits nothing (the failed take waits for --retry).
"$mf" batch $g --inputs "$tmp/clips/*" "$tmp/bad/unreadable.mp4" --out "$o" --slurm "${P[@]}" > "$tmp/s1b.log" 2>&1 || fail "resubmitting a finished batch fails"
grep -q "nothing to submit" "$tmp/s1b.log" || { cat "$tmp/s1b.log"; fail "a finished batch was submitted again"; }

# 2. An array task cancelled while its take runs: the summary says so; the same command resumes to completion. The
#    victim is a take long enough to be running when it is cancelled: a shipped take looped 16 times.
o=$tmp/cancelled
ffmpeg -v error -stream_loop 15 -i "$fx/crema1001_neu.mp4" -c copy "$tmp/clips/long_take.mp4"
n=$((n + 1))
submit "$tmp/s2.log" $g --inputs "$tmp/clips/*" --out "$o" --slurm --cpus-per-task 1 "${P[@]}" || finish_checks slurm_test
list=$(ls "$o"/.batch/slurm/*/takes.csv)
victim=long_take
for _ in $(seq 1 600); do
  grep -q '"running"' "$o/.batch/records/$victim.json" 2>/dev/null && break
  sleep 0.1
done
grep -q '"running"' "$o/.batch/records/$victim.json" 2>/dev/null || fail "cancel: $victim did not start"
idx=$(python3 -c 'import csv, sys
print([r["take"] for r in csv.DictReader(open(sys.argv[1], newline=""))].index(sys.argv[2]))' "$list" "$victim")
sleep 0.5
scancel "${job}_${idx}"
wait_jobs "$job" "$sjob" || fail "cancel: the array did not end"
state=$(summary "$o" | grep "^$victim:" | cut -d: -f2)
[ "$state" = interrupted ] || [ "$state" = lost ] || fail "cancel: $victim is '$state', not interrupted or lost"
[ ! -e "$o/$victim" ] || fail "cancel: the cancelled take has an output folder"
[ "$(summary "$o" | grep -c ':done:0:')" -lt "$n" ] || fail "cancel: every take done although one was cancelled"
echo "cancelled task ${job}_${idx} ($victim): $state; $(summary "$o" | grep -c ':done:0:') of $n done"
submit "$tmp/s3.log" $g --inputs "$tmp/clips/*" --out "$o" --slurm --cpus-per-task 1 "${P[@]}" || finish_checks slurm_test
left=$((n - $(summary "$o" | grep -c ':done:0:')))
grep -q "^moodflow batch: $left takes\? in $left array tasks\?" "$tmp/s3.log" || { cat "$tmp/s3.log"; fail "the resubmission is not of the $left takes left"; }
wait_jobs "$job" "$sjob" || fail "resume: the array did not end"
[ "$(summary "$o" | grep -c ':done:0:')" = "$n" ] || fail "after resuming: $(summary "$o" | tr '\n' ' ')"
for f in "$tmp"/clips/*; do t=$(basename "${f%.*}"); check_take "$o" "$t" "$f"; done
no_partials "$o" "resume"
"$mf" batch $g --inputs "$tmp/clips/*" --out "$o" --summarize > /dev/null || fail "resume: --summarize says not every take is done"

# 3. Refused before anything is submitted: an unknown graph argument. --dry-run writes the scripts only.
jobs_before=$(scontrol show jobs -o 2>/dev/null | grep -c JobId)
"$mf" batch $g --inputs "$tmp/clips/*" --out "$tmp/refused" --slurm --arg bogus=1 "${P[@]}" > "$tmp/r.log" 2>&1
[ $? = 2 ] && grep -q "no argument 'bogus'" "$tmp/r.log" || { cat "$tmp/r.log"; fail "an unknown argument: not refused with exit 2"; }
[ ! -e "$tmp/refused" ] || fail "a refused submission created its output folder"
"$mf" batch $g --inputs "$tmp/clips/*" --out "$tmp/dry" --slurm --dry-run "${P[@]}" > "$tmp/d.log" 2>&1 || fail "--dry-run"
ls "$tmp"/dry/.batch/slurm/*/array.sbatch > /dev/null 2>&1 || fail "--dry-run wrote no script"
[ "$(scontrol show jobs -o 2>/dev/null | grep -c JobId)" = "$jobs_before" ] || fail "a refused or dry-run batch submitted a job"

finish_checks slurm_test
