#!/usr/bin/env bash
# Soak (issue #8, Load): (1) replay at maximum speed — a real take looped for MINUTES of stream time through
# tracking, factoring, retargeting and blend into a CSV: RSS sampled every second (flat within 5% after the first
# 10% of the run?), drops (must be 0 in replay), and every loop compared with a single run of the take, every column
# (video_file marks each pass's first frame as a restart and every stateful node starts again there);
# (2) live overload — a 30 fps paced source into a 50 ms node with `latest` for MINUTES of wall time: latency per
# minute stays bounded and processed + dropped = sent exactly. Writes bench/results/soak_replay.md and
# bench/results/soak_overload.md.
# Usage: bench/soak.sh [MINUTES] [replay|overload|both]   (default 10, both)
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-10}; which=${2:-both}
mf=build/release/apps/moodflow
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fx=tests/fixtures/performer

if [ "$which" != overload ]; then
  bash scripts/train-performer.sh "$mf" "$tmp/t" neutral=$fx/crema1001_neu.mp4 happy=$fx/crema1001_hap.mp4 angry=$fx/crema1001_ang.mp4 > /dev/null
  p=$tmp/t/performer
  perf=(--arg "performer=$p")
  take=$fx/crema1001_hap.mp4
  "$mf" run graphs/soak_replay.toml --set "video.path=$take" --set video.loop=false --set video.duration=0 "${perf[@]}" \
    --set "csv.path=$tmp/short.csv" > "$tmp/short.log" 2>&1 || { cat "$tmp/short.log"; exit 1; }
  start=$(date +%s)
  "$mf" run graphs/soak_replay.toml --set "video.path=$take" --set "video.duration=$((minutes * 60)).0" "${perf[@]}" \
    --set "csv.path=$tmp/soak.csv" --stats > "$tmp/soak.stats" 2>&1 &
  pid=$!
  while kill -0 $pid 2>/dev/null; do
    awk -v t=$(( $(date +%s) - start )) '/^VmRSS:/ { print t, $2 }' /proc/$pid/status 2>/dev/null >> "$tmp/rss.txt" || true
    sleep 1
  done
  wait $pid
  wall=$(( $(date +%s) - start ))
  frames=$(ffprobe -v error -count_frames -select_streams v -show_entries stream=nb_read_frames -of csv=p=0 "$fx/crema1001_hap.mp4")
  /usr/bin/python3 - "$tmp" "$frames" "$wall" "$minutes" > "$tmp/replay.md" <<'PY'
import csv, sys
tmp, per_loop, wall, minutes = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rss = [tuple(map(int, l.split())) for l in open(f"{tmp}/rss.txt") if l.strip()]
after = [r for t, r in rss if t >= 0.1 * rss[-1][0]] or [r for _, r in rss]
lo, hi = min(after), max(after)
rows = list(csv.reader(open(f"{tmp}/soak.csv")))
hdr, rows = rows[0], rows[1:]
first = hdr.index("confidence")  # everything after frame and timestamp: landmarks, pose, y, e, α, rig channels
loops = len(rows) // per_loop
def num(x):
    try: return float(x) if x else 0.0
    except ValueError: return x  # the expression's name
def vals(r): return [num(x) for x in r[first:]]
def diff(a, b): return abs(a - b) if isinstance(a, float) and isinstance(b, float) else float(a != b)
short = list(csv.reader(open(f"{tmp}/short.csv")))[1:]
assert len(short) == per_loop, f"the single run wrote {len(short)} rows for {per_loop} frames"
base = [vals(r) for r in short]
worst, identical, differing_loops = 0.0, 0, 0
per_frame, by_pos = [], [0.0] * per_loop
for k in range(0, loops):
    d = 0.0
    for i in range(per_loop):
        v = vals(rows[k * per_loop + i])
        di = max(diff(a, b) for a, b in zip(v, base[i]))
        identical += di == 0
        per_frame.append(di)
        by_pos[i] = max(by_pos[i], di)
        d = max(d, di)
    worst = max(worst, d)
    differing_loops += d > 0
per_frame.sort()
q = lambda f: per_frame[min(len(per_frame) - 1, int(f * len(per_frame)))] if per_frame else 0.0
stats = open(f"{tmp}/soak.stats").read()
drops = sum(int(l.split()[7]) for l in stats.splitlines() if len(l.split()) > 8 and l.split()[2].isdigit() and l.split()[7].isdigit())
print(f"**Replay at maximum speed**: the happy take ({per_loop} frames) looped for {minutes} min of stream time: {len(rows)} frames "
      f"({loops} loops) in {wall} s of wall time ({len(rows) / max(1, wall):.0f} frames/s), drops {drops}.")
print(f"RSS after the first 10% of the run: {lo / 1024:.1f}–{hi / 1024:.1f} MB (spread {100 * (hi - lo) / lo:.1f}%; target ≤ 5%); "
      f"at the start {rss[0][1] / 1024:.1f} MB, at the end {rss[-1][1] / 1024:.1f} MB.")
print(f"Every loop against a single run of the take: {identical} of {loops * per_loop} frames identical in every column "
      f"(landmarks, pose, y, e, α, rig channels); {differing_loops} of {loops} loops differ somewhere, by at most {worst:.4g}; per frame the largest "
      f"difference is {q(0.5):.4f} p50, {q(0.95):.4f} p95; by position in the loop the worst frames are "
      + ", ".join(f"#{i} ({by_pos[i]:.3f})" for i in sorted(range(per_loop), key=lambda i: -by_pos[i])[:3]) + ".")
print()
PY
fi
if [ "$which" != replay ]; then
  n=$((minutes * 60 * 30))
  "$mf" run graphs/live_overload.toml --set camera.count=$n --set sink.csv="$tmp/ov.csv" --set sink.quiet=true --stats > "$tmp/ov.stats" 2>&1
  /usr/bin/python3 - "$tmp" "$n" "$minutes" > "$tmp/overload.md" <<'PY'
import csv, re, sys
tmp, n, minutes = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
pts = [(int(r["timestamp_us"]) / 1e6, float(r["latency_us"]) / 1e3) for r in csv.DictReader(open(f"{tmp}/ov.csv"))]
stats = open(f"{tmp}/ov.stats").read()
m = re.search(r"^slow\s+busy\s+(\d+)\s+\d+\s+\S+\s+\S+\s+\d+\s+(\d+)", stats, re.M)
calls, drops = (int(m.group(1)), int(m.group(2))) if m else (len(pts), -1)
print(f"**Live overload** for {minutes} min: a 30 fps source ({n} frames) into a 50 ms node with `latest`: {len(pts)} processed + "
      f"{drops} dropped (counted) = {len(pts) + drops} of {n}.")
print()
print("| minute | frames processed | latency p50 ms | p99 ms | max ms |")
print("|---|---|---|---|---|")
for k in range(minutes):
    lat = sorted(l for t, l in pts if k * 60 <= t < (k + 1) * 60)
    if not lat: continue
    q = lambda f: lat[min(len(lat) - 1, int(f * len(lat)))]
    print(f"| {k + 1} | {len(lat)} | {q(0.5):.1f} | {q(0.99):.1f} | {lat[-1]:.1f} |")
print()
PY
fi
for part in replay overload; do
  [ -f "$tmp/$part.md" ] || continue
  { echo "Soak ($part), $(nproc) cores, $(date -u +%F)."; echo; cat "$tmp/$part.md"; } > "bench/results/soak_$part.md"
  cat "bench/results/soak_$part.md"
done
