# The viewer and the live monitor in a real browser (issue #18), sourced by product_test.sh (shipped takes), which
# has trained a bundle and replayed a take: web_checks MOODFLOW BUNDLE GLB CSV SPEECH VIDEO VMC_PORT
#  - `moodflow view GLB --audio SPEECH`: tests/web/browser_check.mjs view: refusals (no token, wrong token, foreign
#    Host and Origin, .., a path outside the site, a WebSocket without the token), the morph weights the page applies
#    at two times equal the CSV's, the two pictures not blank and different in the head's lower half (the jaw), the
#    timeline, playing;
#  - webcam_puppet.toml with its sources swapped for VIDEO and SPEECH, its web_monitor on a fixed port (the token is
#    the user's, kept across runs):
#    browser_check.mjs monitor: frames, α and latency updating, statistics, the avatar's weights the frame's, then the
#    graph run again on the same port: the page reconnects by itself and follows the new run.
# Screenshots go to $MOODFLOW_WEB_SHOTS when set (the README's are made so), else into the test's folder.
# Uses fail/skip from checks.sh; skips when Chromium or puppeteer-core (scripts/setup-tools.sh) is missing.
web_checks() {
  local mf=$1 bundle=$2 glb=$3 csv=$4 speech=$5 video=$6 vmc=$7
  local shots=${MOODFLOW_WEB_SHOTS:-$tmp/shots} check=tests/web/browser_check.mjs
  if ! command -v node > /dev/null || [ ! -d web/node_modules/puppeteer-core ] || [ ! -d web/node_modules/three ]; then
    skip "viewer and monitor in a browser: node or web/node_modules is missing (bash scripts/setup-tools.sh)"; return
  fi
  if [ ! -x /usr/lib/chromium/chromium ] && ! command -v chromium > /dev/null; then
    skip "viewer and monitor in a browser: chromium is not installed (scripts/install-deps.sh)"; return
  fi
  mkdir -p "$shots"
  "$mf" view "$glb" --audio "$speech" > "$tmp/view.url" 2> "$tmp/view.log" &
  local vpid=$!
  for _ in $(seq 100); do [ -s "$tmp/view.url" ] && break; sleep 0.1; done
  local url
  url=$(head -1 "$tmp/view.url")
  if [[ "$url" != http://127.0.0.1:* ]]; then
    cat "$tmp/view.log"; fail "moodflow view printed no URL"
  else
    echo "moodflow view: $url"
    node "$check" view "$url" "$csv" "$shots" > "$tmp/view_check.log" 2>&1 || fail "moodflow view in the browser (above)"
    sed 's/^/  view: /' "$tmp/view_check.log"
  fi
  kill -INT $vpid; wait $vpid
  local vrc=$?
  [ "$vrc" = 0 ] || { cat "$tmp/view.log"; fail "moodflow view: exit $vrc after Ctrl-C"; }
  # The live monitor, through a run, a restart and the next run, with the default token (the user's, kept in
  # XDG_STATE_HOME: here the test's own), so that both runs print the same URL.
  local mport=$((41000 + $$ % 20000)) murl=""
  local live=(graphs/webcam_puppet.toml --set cam.type=video_file --set "cam.path=$video" --set cam.width=0 --set cam.height=0
              --set cam.loop=true --set mic.type=audio_file --set "mic.path=$speech" --set preview.window=false
              --set "vmc.port=$vmc" --set "monitor.port=$mport" --arg "performer=$bundle" --set "csv.path=$tmp/monitor_live.csv")
  XDG_STATE_HOME=$tmp/state "$mf" run "${live[@]}" --set cam.duration=10 > "$tmp/monitor_run1.log" 2>&1 &
  local r1=$!
  for _ in $(seq 300); do
    murl=$(sed -nE "s|.*live monitor: (http://127\.0\.0\.1:$mport/\?token=[0-9a-f]{32})$|\1|p" "$tmp/monitor_run1.log")
    [ -n "$murl" ] && break
    kill -0 $r1 2> /dev/null || break
    sleep 0.1
  done
  [ -n "$murl" ] || fail "the monitor's URL (port $mport, a 32-digit token) is not printed at open"
  [ "$(stat -c %a "$tmp/state/moodflow/monitor_token" 2> /dev/null)" = 600 ] || fail "the user's monitor token is not kept with mode 0600"
  node "$check" monitor "$murl" "$shots" > "$tmp/monitor_check.log" 2>&1 &
  local cpid=$!
  # The second run starts once the page has seen the first and the first has ended.
  for _ in $(seq 600); do grep -q '^RESTART' "$tmp/monitor_check.log" && break; kill -0 $cpid 2> /dev/null || break; sleep 0.1; done
  wait $r1 || { cat "$tmp/monitor_run1.log"; fail "webcam_puppet.toml with the monitor (first run)"; }
  XDG_STATE_HOME=$tmp/state "$mf" run "${live[@]}" --set cam.duration=6 > "$tmp/monitor_run2.log" 2>&1 || { cat "$tmp/monitor_run2.log"; fail "webcam_puppet.toml with the monitor (second run)"; }
  grep -qF "live monitor: $murl" "$tmp/monitor_run2.log" || fail "the second run's URL is not the first's ($murl)"
  wait $cpid || fail "the live monitor in the browser (above)"
  sed 's/^/  monitor: /' "$tmp/monitor_check.log"
  grep -h "live monitor: [0-9]" "$tmp/monitor_run1.log" "$tmp/monitor_run2.log" | sed 's/^/  /'
}
