#!/usr/bin/env bash
# Does a watching page change the live graph? webcam_puppet.toml with its sources swapped for a take (looped, paced
# as live), run three ways in alternation: nobody watching, a page-like WebSocket client that reads every message,
# and a client that connects and then never reads (a stalled tab). Each run's --stats gives the VMC sink's
# end-to-end latency (p50/p99), the tracker's compute p99 and the frames dropped; web_monitor's close line gives the
# messages it sent and skipped. Results: bench/results/web_monitor.md.
# Usage: bench/web_monitor.sh [BUNDLE] [SECONDS] [ROUNDS]   (default out/demo/performer, 20, 3)
set -euo pipefail
cd "$(dirname "$0")/.."
mf=build/release/apps/moodflow
bundle=${1:-out/demo/performer}
secs=${2:-20}
rounds=${3:-3}
video=tests/fixtures/performer/crema1001_hap.mp4
[ -d "$bundle" ] || { echo "no bundle at $bundle (bash scripts/demo.sh makes out/demo/performer)"; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ffmpeg -v error -i "$video" -vn -ac 1 -ar 16000 "$tmp/speech.wav"
port=$((42000 + $$ % 10000))
token=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d " \n")
client() {  # client read|stall: a WebSocket client of the monitor, until killed
  if [ "$1" = stall ]; then
    # A stalled tab: the upgrade, then nothing read, with a small receive buffer (a raw socket: a WebSocket library
    # still reads its socket when paused).
    exec python3 -c '
import socket, sys, time
port, token = int(sys.argv[1]), sys.argv[2]
while True:
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        s.connect(("127.0.0.1", port))
    except OSError:
        time.sleep(0.2); continue
    s.sendall((f"GET /ws?token={token} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://127.0.0.1:{port}\r\n"
               "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n").encode())
    time.sleep(3600)' "$port" "$token"
  fi
  exec node -e '
    const { createRequire } = require("node:module");
    const WebSocket = createRequire(process.argv[1] + "/web/package.json")("ws");
    const [, , port, token] = process.argv;
    const go = () => {
      const ws = new WebSocket(`ws://127.0.0.1:${port}/ws?token=${token}`, { headers: { Origin: `http://127.0.0.1:${port}` } });
      ws.on("error", () => {});
      ws.on("close", () => setTimeout(go, 200));
    };
    go();' "$PWD" "$port" "$token"
}
echo "| round | watching | VMC latency p50/p99/max (µs) | tracker compute p50/p99/max (µs) | frames dropped | monitor: sent / skipped |" > "$tmp/table"
echo "|---|---|---|---|---|---|" >> "$tmp/table"
for r in $(seq "$rounds"); do
  for mode in none read stall; do
    cpid=""
    if [ "$mode" != none ]; then client "$mode" & cpid=$!; fi
    "$mf" run graphs/webcam_puppet.toml --stats --set cam.type=video_file --set "cam.path=$video" --set cam.width=0 --set cam.height=0 \
      --set cam.loop=true --set "cam.duration=$secs" --set mic.type=audio_file --set "mic.path=$tmp/speech.wav" --set preview.window=false \
      --set vmc.port=9 --set "monitor.port=$port" --set "monitor.token=$token" --arg "performer=$bundle" --set "csv.path=$tmp/live.csv" \
      > "$tmp/run.log" 2>&1 || { cat "$tmp/run.log"; exit 1; }
    if [ -n "$cpid" ]; then kill "$cpid" 2> /dev/null || echo "the $mode client had stopped"; wait "$cpid" 2> /dev/null || true; fi
    # --stats rows: id type calls emitted compute(p50/p99/max) wait(...) depth drops latency(p50/p99/max)
    vmc=$(awk '$1 == "vmc" { print $NF }' "$tmp/run.log")
    trk=$(awk '$1 == "track" { print $5 }' "$tmp/run.log")
    drops=$(awk '$1 == "cam" || $1 == "track" { d += $(NF-1) } END { print d + 0 }' "$tmp/run.log")
    mon=$(sed -nE "s/.*live monitor: [0-9]+ page connection\(s\), ([0-9]+) messages sent, ([0-9]+) skipped.*/\1 \/ \2/p" "$tmp/run.log")
    echo "| $r | $mode | ${vmc} | ${trk} | $drops | $mon |" >> "$tmp/table"
    tail -1 "$tmp/table"
  done
done
{
  echo "# web_monitor: the live graph watched and not (bench/web_monitor.sh)"
  echo
  echo "$(date -u +%Y-%m-%d), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')); graphs/webcam_puppet.toml, sources swapped for"
  echo "tests/fixtures/performer/crema1001_hap.mp4 looped for $secs s (paced as live), bundle $bundle. Latency and compute columns: --stats (µs)."
  echo
  cat "$tmp/table"
} > bench/results/web_monitor.md
cat bench/results/web_monitor.md
